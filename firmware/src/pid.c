/**
 * @file pid.c
 * @brief The implementation unit of pid.h: compile this file (and pid_step_avr.S on AVR) once, with
 *        the directory of the generated pid_config.h on the include path. Specification: avrpid.model.
 *
 * The functions that do not depend on the layout are here, with pid_init(), pid_set_params() and
 * the mode-change step of the layouts with the kernel's features, which take the layout's shifts and
 * options as arguments. The rest is in the .inc bodies, each one implementation under one whole-file
 * condition, compiled once per layout of pid_config.h:
 * - pid_layout.inc: the layout's pid_init() and pid_set_params(), which pass its shifts and options on;
 * - pid_special_kernel.inc: likewise its mode-change step, with the kernel's features;
 * - pid_step_int32.inc: the C pid_step() of those layouts with a 32-bit integral, where the assembly
 *   kernel does not run (the int32 terms it uses are in pid_internal.h);
 * - pid_terms_int64.inc, pid_special_int64.inc, pid_step_int64.inc: the int64 arithmetic of weights,
 *   the filter, back-calculation and a 64-bit integral, the mode-change step without the kernel's
 *   features, and the C pid_step() (on AVR the kernel's, with its features and a 48-bit integral).
 */
#include "pid_internal.h"

PID_SHARED void set_manual_any_layout(pid_state_t *state, int16_t output)
{
    state->manual_output = (int16_t)clamp_int32(output, state->params.output_min, state->params.output_max);
    state->flags |= PID_FLAG_MANUAL | PID_FLAG_SPECIAL;
}

void pid_set_automatic(pid_state_t *state)
{
    state->flags &= (uint8_t)~PID_FLAG_MANUAL;
    if (!(state->flags & PID_FLAG_RETUNE)) {
        state->flags &= (uint8_t)~PID_FLAG_SPECIAL;
    }
}

/* A state belongs to one layout, which reads one of the two integrals: both are reset. */
void pid_reset_integrator(pid_state_t *state)
{
    state->integral = clamp_integral(state, 0);
    settle_wide_integral(state, 0);
}

/*
 * pid_init() and pid_set_params() once for every layout: each layout's entry points pass what they need
 * of it, the sum's shift, the integral's and which of the PID_OPTION_* it has.
 */

/* The integral clamped to the limits in force, in its own width: after new limits. */
static void settle_any_integral(pid_state_t *state, uint8_t options)
{
    if (has_option(options, PID_OPTION_WIDE_INTEGRAL)) {
        settle_wide_integral(state, wide_integral_of(state));
    } else {
        state->integral = clamp_integral(state, state->integral);
    }
}

/*
 * One copy for pid_init() and pid_set_params(). sum_shift and integral_shift_down are the layout's own
 * where its scaling is fixed; otherwise the controller's, normalised here, are used.
 */
PID_NOINLINE static void adopt(pid_state_t *state, const pid_params_t *params, uint8_t sum_shift,
                               uint8_t integral_shift_down, uint8_t options)
{
    pid_params_t *own = &state->params;
    int32_t half;

    *own = *params;
    if (!has_option(options, PID_OPTION_FIXED_SCALING)) {
        normalise_scaling(&own->scaling, has_option(options, PID_OPTION_WIDE_INTEGRAL));
        sum_shift = own->scaling.sum_shift;
        integral_shift_down = own->scaling.integral_shift_down;
    }
    half = ((int32_t)1 << sum_shift) >> 1;
    own->p_factor = factor_in_range(params->p_factor);
    own->i_factor = has_option(options, PID_OPTION_INTEGRAL_ACTION) ? factor_in_range(params->i_factor) : (int16_t)0;
    own->d_factor = has_option(options, PID_OPTION_DERIVATIVE_ACTION) ? factor_in_range(params->d_factor) : (int16_t)0;
    normalise_setpoint_factors(own);
    own->output_max = (params->output_max < params->output_min) ? params->output_min : params->output_max;
    own->integral_min = clamp_int32(params->integral_min, -PID_INTEGRAL_LIMIT, PID_INTEGRAL_LIMIT);
    own->integral_max = clamp_int32(params->integral_max, own->integral_min, PID_INTEGRAL_LIMIT);
    /* Round half up: (total + half) / 2^sum_shift is below output_min for totals below min·2^sum_shift −
     * half, and above output_max from (max + 1)·2^sum_shift − half. Both are within 2^15·2^13, so int32
     * holds them; multiplied by the power of two (<< of a negative value would be undefined), which gcc
     * compiles as the shift. */
    state->total_below_min = (int32_t)own->output_min * ((int32_t)1 << sum_shift) - half;
    state->total_above_max = ((int32_t)own->output_max + 1) * ((int32_t)1 << sum_shift) - half;
    scale_wide_limits(state, integral_shift_down);
}

PID_SHARED void init_any_layout(pid_state_t *state, const pid_params_t *params, uint8_t sum_shift,
                            uint8_t integral_shift_down, uint8_t options)
{
    adopt(state, params, sum_shift, integral_shift_down, options);
    /* pid_reset_integrator()'s work, inline: a firmware that never resets links no copy of that. */
    state->integral = clamp_integral(state, 0);
    settle_wide_integral(state, 0);
    state->last_measurement = 0;
    state->manual_output = state->params.output_min;
    /* No mode-change step is pending (the gains it keeps are saved by pid_set_params()). */
    state->flags = 0;
    clear_optional_history(state);
}

#if PID_HAS_RUN_TIME_SCALING
/* Whether the step to come is that of a change of scaling: the integral is still in the old one's units. */
PID_INLINE uint8_t scaling_pending(const pid_state_t *state, uint8_t options)
{
    return (uint8_t)(!has_option(options, PID_OPTION_FIXED_SCALING) && (state->flags & PID_FLAG_RETUNE) &&
                     !same_scaling(&state->retune_scaling, &state->params.scaling));
}

#endif

/*
 * pid_set_params() of every layout: the layout passes its mode-change step, its own shifts and its
 * options. Where its scaling is fixed, parameters of another (normalised) change nothing; elsewhere the
 * new scaling comes with them, and the step of the change moves the integral into its units.
 */
PID_SHARED pid_status_t set_params_any_layout(pid_state_t *state, const pid_params_t *params,
                                              pid_special_step_t special_step, uint8_t sum_shift,
                                              uint8_t p_shift_down, uint8_t d_shift_down, uint8_t integral_shift_down,
                                              uint8_t options)
{
    if (has_option(options, PID_OPTION_FIXED_SCALING)) {
        pid_scaling_t wanted = params->scaling;

        normalise_scaling(&wanted, has_option(options, PID_OPTION_WIDE_INTEGRAL));
        if (wanted.sum_shift != sum_shift || wanted.p_shift_down != p_shift_down ||
            wanted.d_shift_down != d_shift_down || wanted.integral_shift_down != integral_shift_down) {
            return PID_ERROR_SCALING;
        }
    }
    state->special_step = special_step;
    /* Several changes before a step: the correction is against the gains that produced the last output. */
    if (!(state->flags & PID_FLAG_RETUNE)) {
        save_gains(state);
#if PID_HAS_RUN_TIME_SCALING
        state->retune_scaling = state->params.scaling;
#endif
        state->flags |= PID_FLAG_RETUNE | PID_FLAG_SPECIAL;
    }
    adopt(state, params, sum_shift, integral_shift_down, options);
    state->manual_output = (int16_t)clamp_int32(state->manual_output, state->params.output_min,
                                                state->params.output_max);
#if PID_HAS_RUN_TIME_SCALING
    /* A new scaling: the integral stays in the old one's units until the step of the change. */
    if (scaling_pending(state, options)) {
        return PID_OK;
    }
#endif
    settle_any_integral(state, options);
    return PID_OK;
}

#if PID_HAS_RUN_TIME_SCALING
/* A layout's P term at the parameters given, for the step of a change of scaling. */
typedef int64_t (*pid_proportional_t)(const pid_params_t *params, int16_t setpoint, int16_t measurement);

/*
 * The integral and the filter's state, in the old scaling's units, moved into those in force: floored,
 * then clamped (the integral to its limits, the filter's state to ±(2^30 − 1) of the sum). A value scaled
 * up is first brought within one unit of its limits, so that it stays below 2^62.
 */
PID_SHARED void move_history(pid_state_t *state, uint8_t options)
{
    const pid_scaling_t *old = &state->retune_scaling;
    const pid_scaling_t *now = &state->params.scaling;
    int8_t sum_shift = (int8_t)(now->sum_shift - old->sum_shift);
    int8_t shift = (int8_t)(sum_shift + now->integral_shift_down - old->integral_shift_down);
    uint8_t wide = has_option(options, PID_OPTION_WIDE_INTEGRAL);
    int64_t low = wide ? wide_integral_min_of(state) : state->params.integral_min;
    int64_t high = wide ? wide_integral_max_of(state) : state->params.integral_max;
    int64_t value = rescale_within(wide ? wide_integral_of(state) : state->integral, shift, low, high);

    if (wide) {
        settle_wide_integral(state, value);
    } else {
        state->integral = (int32_t)value;
    }
    move_filter_state(state, sum_shift);
}

/*
 * The step of a change of scaling: the old gains in their own scaling, within the new limits taken into
 * its units (inwards), in the state itself (the new parameters and what they derive wait on the stack);
 * then the integral and the filter's state move into the new units, and the integral takes over the P
 * change, both P terms in the new sum's units (the change limited to ±2^30, which changes no clamp).
 */
PID_SHARED int16_t change_scaling(pid_state_t *state, int16_t setpoint, int16_t measurement,
                                  int16_t (*step)(pid_state_t *state, int16_t setpoint, int16_t measurement),
                                  pid_proportional_t proportional, uint8_t options)
{
    pid_params_t *params = &state->params;
    const pid_params_t kept = state->params;
    const int32_t kept_below_min = state->total_below_min;
    const int32_t kept_above_max = state->total_above_max;
    const pid_scaling_t old = state->retune_scaling;
    uint8_t wide = has_option(options, PID_OPTION_WIDE_INTEGRAL);
    int8_t sum_shift = (int8_t)(old.sum_shift - kept.scaling.sum_shift);
    int8_t shift = wide ? sum_shift : (int8_t)(sum_shift + old.integral_shift_down - kept.scaling.integral_shift_down);
    int16_t output;
    int64_t change;

    /* The old gains into the parameters; the new ones left in the retune fields are not read again. */
    swap_gains(state);
    params->scaling = old;
    params->integral_min = (int32_t)-rescale_within(-(int64_t)kept.integral_min, shift, -PID_INTEGRAL_LIMIT,
                                                    PID_INTEGRAL_LIMIT);
    params->integral_max = (int32_t)rescale_within(kept.integral_max, shift, -PID_INTEGRAL_LIMIT, PID_INTEGRAL_LIMIT);
    adopt(state, params, old.sum_shift, old.integral_shift_down, options);
    state->flags &= (uint8_t)~(PID_FLAG_RETUNE | PID_FLAG_SPECIAL);
    settle_any_integral(state, options);
    output = step(state, setpoint, measurement);
    /* Limited to ±2^32: the new P term is below 2^31, so the difference keeps its side of ±2^30. */
    change = rescale_within(proportional(params, setpoint, measurement), (int8_t)-sum_shift, -((int64_t)1 << 32),
                            (int64_t)1 << 32);
    *params = kept;
    state->total_below_min = kept_below_min;
    state->total_above_max = kept_above_max;
    scale_wide_limits(state, kept.scaling.integral_shift_down);
    move_history(state, options);
    change = clamp_int64(change - proportional(params, setpoint, measurement), -PID_DECISIVE, PID_DECISIVE);
    if (wide) {
        settle_wide_integral(state, wide_integral_of(state) + scale_up(change, kept.scaling.integral_shift_down));
    } else {
        state->integral = (int32_t)clamp_int64(state->integral + scale_up(change, kept.scaling.integral_shift_down),
                                               params->integral_min, params->integral_max);
    }
    return output;
}
#endif

#if PID_ANY_LAYOUT(PID_KERNEL_FEATURES_OF)
/* What the mode-change step shared by the layouts with the kernel's features needs of one of them: its
 * shifts, its options (PID_OPTION_*) and its pid_step(). */
typedef struct {
    int16_t (*step)(pid_state_t *state, int16_t setpoint, int16_t measurement);
#if PID_HAS_RUN_TIME_SCALING
    pid_proportional_t proportional; /* for the step of a change of scaling; 0 where the scaling is fixed */
#endif
    uint8_t sum_shift;
    uint8_t p_shift_down;
    uint8_t d_shift_down;
    uint8_t integral_shift_down;
    uint8_t options;
} pid_kernel_layout_t;

/*
 * The integral = clamp(base + value·2^shift, its limits), base 0 or (keep) the integral, for |value| <=
 * 2^30 in the sum's units. A 32-bit integral by integrate_scaled(): its shift is at most 29 (the sum's
 * and the integral's together, which the generated header's checks and normalise_scaling() keep so). A
 * 64-bit one in int64: |integral| <= 2^61 and the shifted value <= 2^62, below 2^63.
 */
PID_INLINE void add_to_any_integral(pid_state_t *state, uint8_t keep, int32_t value, uint8_t shift, uint8_t options)
{
    if (has_kernel_option(options, PID_OPTION_WIDE_INTEGRAL)) {
        settle_wide_integral(state, (keep ? wide_integral_of(state) : 0) + scale_up(value, shift));
        return;
    }
    state->integral = integrate_scaled(&state->params, keep ? state->integral : 0, value, shift);
}

/*
 * −value, exactly for every P term (|P| < 2^31). Saturating at −2^31, which no P term reaches, keeps it
 * defined for every int32 also where an analyser does not see the products' bounds.
 */
PID_INLINE int32_t negated(int32_t value)
{
    return (value == INT32_MIN) ? INT32_MAX : -value;
}

/* The P term of pid_internal.h with a layout's shift and options at run time: one copy, for the step below. */
PID_NOINLINE static int32_t proportional_of(int16_t p_factor, pid_difference_t error, int16_t measurement,
                                            uint8_t shift_down, uint8_t options)
{
    return kernel_proportional(p_factor, error, measurement, shift_down,
                               has_kernel_option(options, PID_OPTION_P_ON_MEASUREMENT),
                               has_kernel_option(options, PID_OPTION_REVERSE_ACTING));
}

/*
 * The mode-change step of every layout with the kernel's features, 32-bit integral or wide: pid_step()
 * hands over to it in manual mode and after pid_set_params(). P and D are formed as in the C step, and
 * P + D is used limited to ±2^30, as is the P change of a gain change; that changes nothing, because
 * beyond it the integral goes to a limit either way (|limits| <= 2^29 in the sum's units).
 */
PID_SHARED int16_t step_special_kernel_layout(pid_state_t *state, int16_t setpoint, int16_t measurement,
                                              const pid_kernel_layout_t *layout)
{
    const pid_params_t *params = &state->params;
    uint8_t options = layout->options;
    uint8_t fixed = has_kernel_option(options, PID_OPTION_FIXED_SCALING);
    uint8_t sum_shift = fixed ? layout->sum_shift : params->scaling.sum_shift;
    uint8_t p_shift_down = fixed ? layout->p_shift_down : params->scaling.p_shift_down;
    uint8_t d_shift_down = fixed ? layout->d_shift_down : params->scaling.d_shift_down;
    uint8_t integral_shift_down = fixed ? layout->integral_shift_down : params->scaling.integral_shift_down;
    uint8_t reverse = has_kernel_option(options, PID_OPTION_REVERSE_ACTING);
    uint8_t manual = (uint8_t)(state->flags & PID_FLAG_MANUAL);
    pid_difference_t error = directed_difference(setpoint, measurement, reverse);
    int16_t output;
    int32_t proportional; /* P at the gains in force (manual), or at the old ones (a change) */
    int32_t other;        /* D (manual), or −P at the new gains (a change) */
    int32_t addition;

    if (manual) {
        /* Tracking: the integral that makes the automatic output equal the manual one, from P + D. It
         * follows the parameters in force, so a pending change has nothing left to take over. */
        other = kernel_derivative(state, measurement, d_shift_down, reverse,
                                  has_kernel_option(options, PID_OPTION_DERIVATIVE_ACTION));
        proportional = proportional_of(params->p_factor, error, measurement, p_shift_down, options);
        state->last_measurement = measurement;
        state->flags = PID_FLAG_HAS_LAST | PID_FLAG_MANUAL | PID_FLAG_SPECIAL;
        output = state->manual_output;
    } else if (state->flags & PID_FLAG_RETUNE) {
#if PID_HAS_RUN_TIME_SCALING
        if (scaling_pending(state, options)) {
            return change_scaling(state, setpoint, measurement, layout->step, layout->proportional, options);
        }
#endif
        /* This step with the old gains and the new limits; the integral then takes over the P change. */
        state->flags &= (uint8_t)~(PID_FLAG_RETUNE | PID_FLAG_SPECIAL);
        swap_gains(state);
        output = layout->step(state, setpoint, measurement);
        swap_gains(state);
        proportional = proportional_of(state->retune_p_factor, error, measurement, p_shift_down, options);
        other = negated(proportional_of(params->p_factor, error, measurement, p_shift_down, options));
    } else {
        state->flags &= (uint8_t)~PID_FLAG_SPECIAL;
        return layout->step(state, setpoint, measurement);
    }
    addition = limited_sum(proportional, other);
    if (manual) {
        /* The integral to track it is manual_output·2^sum_shift − (P + D): |manual_output|·2^sum_shift <=
         * 2^28, so the difference is below 2^31. */
        int32_t wanted = (int32_t)output * ((int32_t)1 << sum_shift) - addition;

        addition = clamp_int32(wanted, -PID_DECISIVE, PID_DECISIVE);
    }
    add_to_any_integral(state, (uint8_t)!manual, addition, integral_shift_down, options);
    return output;
}
#endif

/* Each pass compiles the bodies for one layout. */
#define PID_LAYOUT_INDEX 0
#include "pid_layout.inc"
#include "pid_special_kernel.inc"
#include "pid_step_int32.inc"
#include "pid_terms_int64.inc"
#include "pid_special_int64.inc"
#include "pid_step_int64.inc"
#undef settle_integral
#undef PID_LAYOUT_INDEX

#if PID_LAYOUT_COUNT > 1
#define PID_LAYOUT_INDEX 1
#include "pid_layout.inc"
#include "pid_special_kernel.inc"
#include "pid_step_int32.inc"
#include "pid_terms_int64.inc"
#include "pid_special_int64.inc"
#include "pid_step_int64.inc"
#undef settle_integral
#undef PID_LAYOUT_INDEX
#endif

#if PID_LAYOUT_COUNT > 2
#define PID_LAYOUT_INDEX 2
#include "pid_layout.inc"
#include "pid_special_kernel.inc"
#include "pid_step_int32.inc"
#include "pid_terms_int64.inc"
#include "pid_special_int64.inc"
#include "pid_step_int64.inc"
#undef settle_integral
#undef PID_LAYOUT_INDEX
#endif

#if PID_LAYOUT_COUNT > 3
#define PID_LAYOUT_INDEX 3
#include "pid_layout.inc"
#include "pid_special_kernel.inc"
#include "pid_step_int32.inc"
#include "pid_terms_int64.inc"
#include "pid_special_int64.inc"
#include "pid_step_int64.inc"
#undef settle_integral
#undef PID_LAYOUT_INDEX
#endif
