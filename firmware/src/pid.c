/**
 * @file pid.c
 * @brief The implementation unit of pid.h: compile this file (and pid_step_avr.S on AVR) once, with
 *        the directory of the generated pid_config.h on the include path. Specification: avrpid.model.
 *
 * The functions that do not depend on the layout are here. Those that do are in the .inc bodies,
 * each one implementation under one whole-file condition, compiled once per layout of pid_config.h:
 * - pid_layout.inc: the layout's pid_init() and pid_set_params(), which call the shared ones here;
 * - pid_kernel_terms.inc, pid_special_int32.inc, pid_step_int32.inc: the int32 arithmetic of the
 *   kernel layouts, their mode-change step, and their C pid_step() where the assembly kernel does
 *   not run;
 * - pid_terms_int64.inc, pid_special_int64.inc, pid_step_int64.inc: the same for weights, the filter,
 *   back-calculation and a 64-bit integral (whose pid_step() with the kernel's features is the
 *   assembly kernel's on AVR).
 */
#include <stddef.h>

#include "pid_internal.h"

#if PID_ASSEMBLY_CORE
/* pid_step_avr.S addresses the state by the offsets in pid_internal.h. */
#define PID_REQUIRE_OFFSET(type, field, offset) \
    typedef char pid_requires_##type##_##field[offsetof(type, field) == (offset) ? 1 : -1]
PID_REQUIRE_OFFSET(pid_params_t, p_factor, PID_OFFSET_P_FACTOR);
PID_REQUIRE_OFFSET(pid_params_t, i_factor, PID_OFFSET_I_FACTOR);
PID_REQUIRE_OFFSET(pid_params_t, d_factor, PID_OFFSET_D_FACTOR);
PID_REQUIRE_OFFSET(pid_params_t, output_min, PID_OFFSET_OUTPUT_MIN);
PID_REQUIRE_OFFSET(pid_params_t, output_max, PID_OFFSET_OUTPUT_MAX);
PID_REQUIRE_OFFSET(pid_params_t, integral_min, PID_OFFSET_INTEGRAL_MIN);
PID_REQUIRE_OFFSET(pid_params_t, integral_max, PID_OFFSET_INTEGRAL_MAX);
PID_REQUIRE_OFFSET(pid_state_t, integral, PID_OFFSET_INTEGRAL);
PID_REQUIRE_OFFSET(pid_state_t, last_measurement, PID_OFFSET_LAST_MEASUREMENT);
PID_REQUIRE_OFFSET(pid_state_t, manual_output, PID_OFFSET_MANUAL_OUTPUT);
PID_REQUIRE_OFFSET(pid_state_t, retune_p_factor, PID_OFFSET_RETUNE_P_FACTOR);
PID_REQUIRE_OFFSET(pid_state_t, flags, PID_OFFSET_FLAGS);
#if PID_HAS_WIDE_INTEGRAL
PID_REQUIRE_OFFSET(pid_state_t, wide_integral, PID_OFFSET_WIDE_INTEGRAL);
#endif
#endif

void pid_set_manual(pid_state_t *state, int16_t output)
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
#if PID_HAS_WIDE_INTEGRAL
    state->wide_integral = clamp_int64(0, state->wide_integral_min, state->wide_integral_max);
#endif
}

/*
 * pid_init() and pid_set_params() once for every layout: each layout's entry points pass what they need
 * of it, the sum's shift, the integral's and which of these options it has.
 */
/* With several layouts, one copy: gcc would otherwise inline them into each layout's entry points. */
#if defined(__GNUC__) && PID_LAYOUT_COUNT > 1
#define PID_SHARED __attribute__((noinline)) static
#else
#define PID_SHARED static
#endif

#define PID_OPTION_INTEGRAL_ACTION 0x01u
#define PID_OPTION_DERIVATIVE_ACTION 0x02u
#define PID_OPTION_WIDE_INTEGRAL 0x04u

/* clamp(value, the integral's limits), stored as the integral: the 64-bit one with a wide integral. */
static void settle_any_integral(pid_state_t *state, int64_t value, uint8_t options)
{
#if PID_HAS_WIDE_INTEGRAL
    if (options & PID_OPTION_WIDE_INTEGRAL) {
        state->wide_integral = clamp_int64(value, state->wide_integral_min, state->wide_integral_max);
        return;
    }
#endif
    (void)options;
    state->integral = (int32_t)clamp_int64(value, state->params.integral_min, state->params.integral_max);
}

static int64_t any_integral_of(const pid_state_t *state, uint8_t options)
{
#if PID_HAS_WIDE_INTEGRAL
    if (options & PID_OPTION_WIDE_INTEGRAL) {
        return state->wide_integral;
    }
#endif
    (void)options;
    return state->integral;
}

static void adopt(pid_state_t *state, const pid_params_t *params, uint8_t sum_shift, uint8_t integral_shift_down,
                  uint8_t options)
{
    pid_params_t *own = &state->params;
    int32_t unit = (int32_t)1 << sum_shift;

    *own = *params;
    own->p_factor = factor_in_range(params->p_factor);
    own->i_factor = (options & PID_OPTION_INTEGRAL_ACTION) ? factor_in_range(params->i_factor) : (int16_t)0;
    own->d_factor = (options & PID_OPTION_DERIVATIVE_ACTION) ? factor_in_range(params->d_factor) : (int16_t)0;
#if PID_HAS_P_SETPOINT_FACTOR
    own->p_setpoint_factor = factor_in_range(params->p_setpoint_factor);
#endif
#if PID_HAS_D_SETPOINT_FACTOR
    own->d_setpoint_factor = factor_in_range(params->d_setpoint_factor);
#endif
    own->output_max = (params->output_max < params->output_min) ? params->output_min : params->output_max;
    own->integral_min = clamp_int32(params->integral_min, -PID_INTEGRAL_LIMIT, PID_INTEGRAL_LIMIT);
    own->integral_max = clamp_int32(params->integral_max, own->integral_min, PID_INTEGRAL_LIMIT);
    /* |limit|·2^sum_shift <= 2^15·2^13: int32 holds it; the half step rounds half up. */
    state->total_below_min = own->output_min * unit - (unit >> 1);
    state->total_above_max = own->output_max * unit + (unit >> 1);
#if PID_HAS_WIDE_INTEGRAL
    state->wide_integral_min = scale_up(own->integral_min, integral_shift_down);
    state->wide_integral_max = scale_up(own->integral_max, integral_shift_down);
#endif
    (void)integral_shift_down;
}

PID_SHARED void init_any_layout(pid_state_t *state, const pid_params_t *params, uint8_t sum_shift,
                            uint8_t integral_shift_down, uint8_t options)
{
    adopt(state, params, sum_shift, integral_shift_down, options);
    state->integral = 0;
#if PID_HAS_WIDE_INTEGRAL
    state->wide_integral = 0;
#endif
    settle_any_integral(state, 0, options);
    state->last_measurement = 0;
    state->manual_output = state->params.output_min;
    save_gains(state);
    state->flags = 0;
#if PID_HAS_LAST_SETPOINT
    state->last_setpoint = 0;
#endif
#if PID_HAS_FILTER
    state->derivative = 0;
    state->derivative_fraction = 0;
#endif
}

PID_SHARED void set_params_any_layout(pid_state_t *state, const pid_params_t *params, uint8_t sum_shift,
                                  uint8_t integral_shift_down, uint8_t options)
{
    /* Several changes before a step: the correction is against the gains that produced the last output. */
    if (!(state->flags & PID_FLAG_RETUNE)) {
        save_gains(state);
        state->flags |= PID_FLAG_RETUNE | PID_FLAG_SPECIAL;
    }
    adopt(state, params, sum_shift, integral_shift_down, options);
    settle_any_integral(state, any_integral_of(state, options), options);
    state->manual_output = (int16_t)clamp_int32(state->manual_output, state->params.output_min,
                                                state->params.output_max);
}

/* Each pass compiles the bodies for one layout; PID_STEP_INLINE is chosen per layout. */
#define PID_LAYOUT_INDEX 0
#include "pid_layout.inc"
#include "pid_kernel_terms.inc"
#include "pid_special_int32.inc"
#include "pid_step_int32.inc"
#include "pid_terms_int64.inc"
#include "pid_special_int64.inc"
#include "pid_step_int64.inc"
#undef PID_STEP_INLINE
#undef integral_of
#undef settle_integral
#undef PID_LAYOUT_INDEX

#if PID_LAYOUT_COUNT > 1
#define PID_LAYOUT_INDEX 1
#include "pid_layout.inc"
#include "pid_kernel_terms.inc"
#include "pid_special_int32.inc"
#include "pid_step_int32.inc"
#include "pid_terms_int64.inc"
#include "pid_special_int64.inc"
#include "pid_step_int64.inc"
#undef PID_STEP_INLINE
#undef integral_of
#undef settle_integral
#undef PID_LAYOUT_INDEX
#endif

#if PID_LAYOUT_COUNT > 2
#define PID_LAYOUT_INDEX 2
#include "pid_layout.inc"
#include "pid_kernel_terms.inc"
#include "pid_special_int32.inc"
#include "pid_step_int32.inc"
#include "pid_terms_int64.inc"
#include "pid_special_int64.inc"
#include "pid_step_int64.inc"
#undef PID_STEP_INLINE
#undef integral_of
#undef settle_integral
#undef PID_LAYOUT_INDEX
#endif

#if PID_LAYOUT_COUNT > 3
#define PID_LAYOUT_INDEX 3
#include "pid_layout.inc"
#include "pid_kernel_terms.inc"
#include "pid_special_int32.inc"
#include "pid_step_int32.inc"
#include "pid_terms_int64.inc"
#include "pid_special_int64.inc"
#include "pid_step_int64.inc"
#undef PID_STEP_INLINE
#undef integral_of
#undef settle_integral
#undef PID_LAYOUT_INDEX
#endif
