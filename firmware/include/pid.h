/**
 * @file pid.h
 * @brief avrpid: fixed-point discrete PID controller (AVR221's algorithm, its
 *        "further development" list delivered).
 *
 * Once per sample period T the controller computes
 *
 *     u(n) = Kp·(b·r − y) + Σ Ki·T·e(k) + Kd/T·Δ(c·r − y)      (e = r − y)
 *
 * with output limits and anti-windup, optional setpoint weights b and c, an
 * optional first-order derivative filter, manual mode with bumpless
 * transfer, and reverse action. All of it is fixed point: factors are
 * integers produced by `avrpid gen`, which writes `pid_config.h`. That
 * header also selects the features at compile time, so an unused feature
 * costs neither cycles nor bytes; this file includes it, so put the
 * directory holding the generated header on the include path.
 *
 * **Several controllers.** pid_config.h describes one or more controllers
 * and up to four layouts (features, and the scaling where it is fixed:
 * elsewhere each controller's scaling is in its parameters); controllers
 * that share a layout share its code. The functions that depend on the layout exist once
 * per layout k as pid_init_l<k>(), pid_step_l<k>(), pid_set_params_l<k>() and
 * pid_set_manual_l<k>(); pid_config.h names them for each controller, e.g.
 * pid_speed_step() with PID_SPEED_PARAMS_INIT, or, for a configuration with
 * one unnamed controller, pid_init(), pid_step(), pid_set_params() and
 * pid_set_manual() with PID_PARAMS_INIT. The state and parameter types are
 * the same for every controller, as are pid_set_automatic() and
 * pid_reset_integrator(). The descriptions below use the plain names.
 *
 * The file is portable C99 (fixed-width types only, no floating point, no
 * target headers) and is compiled unchanged for the host tests and for AVR.
 * The Python module `avrpid.model` is the executable specification: this code
 * matches it bit for bit for every int16 input and every accepted parameter.
 */
#ifndef AVRPID_PID_H
#define AVRPID_PID_H

/** Library version, major.minor.patch (see CHANGELOG.md); AVRPID_VERSION is 10000·major + 100·minor + patch. */
#define AVRPID_VERSION_MAJOR 0
#define AVRPID_VERSION_MINOR 2
#define AVRPID_VERSION_PATCH 0
#define AVRPID_VERSION (AVRPID_VERSION_MAJOR * 10000L + AVRPID_VERSION_MINOR * 100L + AVRPID_VERSION_PATCH)

/** Version of the API and parameter layout; `pid_config.h` checks it. */
#define PID_API_VERSION 3

/** AVR221's scaling: factors are gains × 2^7 unless the generator chose otherwise. */
#define PID_SCALING_SHIFT 7
/** 2^PID_SCALING_SHIFT, AVR221's SCALING_FACTOR. */
#define PID_SCALING_FACTOR 128

/** Largest accepted P, I and D factor (INT16_MAX). pid_init() treats a negative factor as 0. */
#define PID_FACTOR_MAX 32767
/** Largest filter or tracking factor: 65535/65536, just below 1. */
#define PID_UNIT_FRACTION_MAX 65535
/**
 * Bound on |integral limits| (2^29). pid_init() clamps ::pid_params_t::integral_min
 * and integral_max to it. The bound is what lets pid_step() work in int32.
 */
#define PID_INTEGRAL_LIMIT 0x20000000L

/** The ranges of pid_scaling_t's shifts, which pid_init() keeps them in. */
#define PID_SUM_SHIFT_MAX 13
#define PID_TERM_SHIFT_MAX 30
#define PID_INTEGRAL_SHIFT_DOWN_MAX 32
/** A 32-bit integral's shift and the sum's together at most. */
#define PID_NARROW_INTEGRAL_SHIFT_MAX 29

/** What pid_set_params() returns. */
#define PID_OK 0
/** The parameters' scaling differs from the one in force: nothing was changed. */
#define PID_ERROR_SCALING (-1)

/** What pid_params_from_gains() returns for a field it cannot take (see avrpid.gen.gains_to_params). */
#define PID_ERROR_KP (-2)
#define PID_ERROR_TI (-3)
#define PID_ERROR_TD (-4)
#define PID_ERROR_SAMPLE_PERIOD (-5)
#define PID_ERROR_B (-6)
#define PID_ERROR_C (-7)
#define PID_ERROR_N (-8)
#define PID_ERROR_TT (-9)
#define PID_ERROR_OUTPUT (-10)
#define PID_ERROR_MAX_I_TERM (-11)
#define PID_ERROR_INPUT (-12)

/** Values of PID_SETPOINT_WEIGHT_P (b) and PID_SETPOINT_WEIGHT_D (c) in pid_config.h. */
#define PID_WEIGHT_ZERO 0
#define PID_WEIGHT_ONE 1
#define PID_WEIGHT_FRACTION 2

/** Values of PID_ANTI_WINDUP in pid_config.h. */
#define PID_ANTI_WINDUP_CLAMP 0
#define PID_ANTI_WINDUP_BACK_CALCULATION 1

#include "pid_config.h"

#include "pid_config_check.h"

/*
 * PID_ANY_LAYOUT(test) is 1 when test(k) holds for a layout k of pid_config.h. The types below are
 * shared by every controller of the firmware, so they hold the fields of every feature any of them uses.
 */
#define PID_ANY_LAYOUT(test) \
    (test(0) || (PID_LAYOUT_COUNT > 1 && test(1)) || (PID_LAYOUT_COUNT > 2 && test(2)) || \
     (PID_LAYOUT_COUNT > 3 && test(3)))
#define PID_USES_P_SETPOINT_FACTOR(k) (PID_L##k##_SETPOINT_WEIGHT_P == PID_WEIGHT_FRACTION)
#define PID_USES_D_SETPOINT_FACTOR(k) (PID_L##k##_SETPOINT_WEIGHT_D == PID_WEIGHT_FRACTION)
#define PID_USES_LAST_SETPOINT(k) (PID_L##k##_SETPOINT_WEIGHT_D != PID_WEIGHT_ZERO)
#define PID_USES_FILTER(k) (PID_L##k##_DERIVATIVE_FILTER)
#define PID_USES_TRACKING(k) (PID_L##k##_ANTI_WINDUP == PID_ANTI_WINDUP_BACK_CALCULATION)
#define PID_USES_WIDE_INTEGRAL(k) (PID_L##k##_WIDE_INTEGRAL)
#define PID_USES_RUN_TIME_SCALING(k) (!PID_L##k##_FIXED_SCALING)
#if PID_ANY_LAYOUT(PID_USES_P_SETPOINT_FACTOR)
#define PID_HAS_P_SETPOINT_FACTOR 1
#else
#define PID_HAS_P_SETPOINT_FACTOR 0
#endif
#if PID_ANY_LAYOUT(PID_USES_D_SETPOINT_FACTOR)
#define PID_HAS_D_SETPOINT_FACTOR 1
#else
#define PID_HAS_D_SETPOINT_FACTOR 0
#endif
#if PID_ANY_LAYOUT(PID_USES_LAST_SETPOINT)
#define PID_HAS_LAST_SETPOINT 1
#else
#define PID_HAS_LAST_SETPOINT 0
#endif
#if PID_ANY_LAYOUT(PID_USES_FILTER)
#define PID_HAS_FILTER 1
#else
#define PID_HAS_FILTER 0
#endif
#if PID_ANY_LAYOUT(PID_USES_TRACKING)
#define PID_HAS_TRACKING 1
#else
#define PID_HAS_TRACKING 0
#endif
#if PID_ANY_LAYOUT(PID_USES_RUN_TIME_SCALING)
#define PID_HAS_RUN_TIME_SCALING 1
#else
#define PID_HAS_RUN_TIME_SCALING 0
#endif
#if PID_ANY_LAYOUT(PID_USES_WIDE_INTEGRAL)
#define PID_HAS_WIDE_INTEGRAL 1
#else
#define PID_HAS_WIDE_INTEGRAL 0
#endif
/** Bytes of the optional fields of pid_params_t and its scaling, before the state's own fields (the
 *  kernel's offsets). */
#define PID_PARAMS_OPTIONAL_BYTES \
    (2 * (PID_HAS_P_SETPOINT_FACTOR + PID_HAS_D_SETPOINT_FACTOR + PID_HAS_FILTER + PID_HAS_TRACKING) + 4)

/** Bits of pid_state_t::flags. */
#define PID_FLAG_HAS_LAST 0x01
/** Manual mode or a gain change pending: pid_step() hands over to pid_step_special(). */
#define PID_FLAG_SPECIAL 0x02
/** The last automatic output was clamped at output_max / output_min (conditional integration). */
#define PID_FLAG_ABOVE_MAX 0x04
#define PID_FLAG_BELOW_MIN 0x08
#define PID_FLAG_MANUAL 0x10
/** pid_set_params() was called; the next step makes the change bumpless. */
#define PID_FLAG_RETUNE 0x20

#ifndef __ASSEMBLER__

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef int8_t pid_status_t;

/**
 * A controller's scaling (see ::pid_params_t): each shift is a bit count. Where the layout's scaling is
 * fixed (PID_L<k>_FIXED_SCALING 1: the layouts the assembly kernel runs, and those whose features no
 * other controller of the firmware has with another scaling) it is compiled in: pid_init() does not
 * read this, and pid_set_params() refuses another.
 */
typedef struct {
    uint8_t sum_shift;           /**< F: the sum of the terms is in 2^-F output counts; 0..PID_SUM_SHIFT_MAX. */
    uint8_t p_shift_down;        /**< Bits the P product is shifted down into the sum; 0..PID_TERM_SHIFT_MAX. */
    uint8_t d_shift_down;        /**< Likewise the D product. */
    uint8_t integral_shift_down; /**< The integral is this many bits finer than the sum: with the sum's at
                                      most PID_NARROW_INTEGRAL_SHIFT_MAX for a 32-bit integral, at most
                                      PID_INTEGRAL_SHIFT_DOWN_MAX for a 64-bit one. */
} pid_scaling_t;

/**
 * Controller parameters. Initialise from `PID_PARAMS_INIT` in `pid_config.h`, or compute them on the
 * device from physical gains with pid_params_from_gains().
 *
 * Units (the scaling: the layout's PID_L<k>_* where it is fixed, else
 * ::pid_params_t::scaling): the sum of the terms is in 2^-sum_shift output
 * counts. The P and D products are shifted down by p_shift_down and
 * d_shift_down bits into it; the integral is held in 2^-(sum_shift +
 * integral_shift_down) output counts, so it is in output units whatever the
 * gains, and a gain change does not rescale it. With WIDE_INTEGRAL the
 * integral is 64 bits (pid_state_t::wide_integral), and integral_min and
 * integral_max are in the sum's units instead, since its own are too fine
 * for int32.
 */
typedef struct {
    int16_t p_factor;      /**< Kp scaled, 0..PID_FACTOR_MAX. */
    int16_t i_factor;      /**< Kp·T/Ti scaled to the integral's units, 0..PID_FACTOR_MAX; 0 without
                                PID_INTEGRAL_ACTION, whatever is given. */
    int16_t d_factor;      /**< Kp·Td/T scaled, 0..PID_FACTOR_MAX; 0 without PID_DERIVATIVE_ACTION. */
    int16_t output_min;    /**< Lowest output value. */
    int16_t output_max;    /**< Highest output value, >= output_min. */
    int32_t integral_min;  /**< Lowest integral, in its units (the sum's, with WIDE_INTEGRAL); normally
                                output_min in them. */
    int32_t integral_max;  /**< Highest integral, likewise; normally output_max. */
#if PID_HAS_P_SETPOINT_FACTOR
    int16_t p_setpoint_factor;  /**< b·p_factor, rounded: the setpoint's share of the P term. */
#endif
#if PID_HAS_D_SETPOINT_FACTOR
    int16_t d_setpoint_factor;  /**< c·d_factor, rounded: the setpoint's share of the D term. */
#endif
#if PID_HAS_FILTER
    uint16_t filter_factor;  /**< 65536·T/(T + Td/N), rounded: the filter's step towards the raw D term. */
#endif
#if PID_HAS_TRACKING
    uint16_t tracking_factor;  /**< 65536·T/Tt, rounded: how much of the saturation excess is fed back. */
#endif
    pid_scaling_t scaling;     /**< The factors' scaling, where the layout's is not fixed. */
} pid_params_t;

typedef struct pid_state pid_state_t;

/**
 * The step that runs in manual mode and at a gain change. pid_set_manual() and pid_set_params() store
 * their layout's in the state, so a firmware that never calls either links none of that code.
 */
typedef int16_t (*pid_special_step_t)(pid_state_t *state, int16_t setpoint, int16_t measurement);

/**
 * Controller state. Treat as opaque: it holds a normalised copy of the
 * parameters and the output thresholds derived from them once, so that
 * pid_step() does not recompute them every sample.
 */
struct pid_state {
    /* What every step reads first, so that avr-gcc reaches it within ldd's 63-byte displacement in any
     * firmware (the kernel's offsets are pid_internal.h's); what only a mode change reads follows. */
    pid_params_t params;       /**< Parameters as normalised by pid_init(). */
    int32_t integral;          /**< The integral, in 2^-(sum_shift + integral_shift_down) output counts. */
    int32_t total_below_min;   /**< Sums below this round under output_min. */
    int32_t total_above_max;   /**< Sums at or above this round over output_max. */
    int16_t last_measurement;  /**< y(n−1), valid with PID_FLAG_HAS_LAST. */
    uint8_t flags;             /**< PID_FLAG_*: history valid, manual mode, last output clamped, ... */
#if PID_HAS_LAST_SETPOINT
    int16_t last_setpoint;     /**< r(n−1), for the derivative of c·r; valid with PID_FLAG_HAS_LAST. */
#endif
#if PID_HAS_FILTER
    int32_t derivative;        /**< The filtered D term, in the sum's units ... */
    uint16_t derivative_fraction; /**< ... plus this many 2^-16 of them. */
#endif
#if PID_HAS_WIDE_INTEGRAL
    int64_t wide_integral;     /**< The integral of a layout with PID_L<k>_WIDE_INTEGRAL, for `integral`. */
#endif
    pid_special_step_t special_step; /**< What pid_step() hands over to with PID_FLAG_SPECIAL. */
    int16_t manual_output;     /**< The output while PID_FLAG_MANUAL is set. */
    int16_t retune_p_factor;   /**< The factors before pid_set_params(), while PID_FLAG_RETUNE is set. */
    int16_t retune_i_factor;
    int16_t retune_d_factor;
#if PID_HAS_P_SETPOINT_FACTOR
    int16_t retune_p_setpoint_factor;
#endif
#if PID_HAS_D_SETPOINT_FACTOR
    int16_t retune_d_setpoint_factor;
#endif
#if PID_HAS_FILTER
    uint16_t retune_filter_factor;
#endif
#if PID_HAS_TRACKING
    uint16_t retune_tracking_factor;
#endif
#if PID_HAS_RUN_TIME_SCALING
    pid_scaling_t retune_scaling; /**< Their scaling, in whose units the integral and the filter's state
                                       stay until the step of the change. */
#endif
#if PID_HAS_WIDE_INTEGRAL
    int64_t wide_integral_min; /**< The wide integral's limits: integral_min and integral_max (in the sum's units) scaled. */
    int64_t wide_integral_max;
#endif
};

/**
 * @fn void pid_init(pid_state_t *state, const pid_params_t *params)
 * @brief Initialise a controller: copy and normalise @p params, set the
 *        integral to 0 (or the nearest limit), forget the previous inputs and
 *        select automatic mode.
 *
 * Normalisation makes every representable ::pid_params_t safe: factors are
 * clamped to their ranges (and i_factor, d_factor kept at 0 where the layout
 * compiles out integral or derivative action), the integral limits to ±PID_INTEGRAL_LIMIT with
 * integral_max >= integral_min, an output_max below output_min is raised
 * to output_min, and each shift of the scaling is kept within its range
 * (a 32-bit integral's lowered until it and the sum's add up to at most
 * PID_NARROW_INTEGRAL_SHIFT_MAX). The generator never emits such values.
 *
 * @param state  Controller state to initialise; must not be NULL.
 * @param params Parameters to copy; the caller may discard them afterwards.
 */

/**
 * @fn int16_t pid_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
 * @brief Run one sample of the controller.
 *
 * With s = −1 when PID_REVERSE_ACTING, else 1, e = s·(r − y), and the
 * previous inputs r', y' (equal to r, y on the first step, so nothing kicks):
 *
 *     P = floor(s·(Pb·r − P·y) / 2^p_shift_down)            Pb = P·b
 *     D = floor(s·(Dc·(r − r') + D·(y' − y)) / 2^d_shift_down)   Dc = D·c
 *     filtered: d += floor((clamp(D, ±(2^30 − 1))·2^16 − d)·filter_factor / 2^16),
 *               D = floor(d / 2^16)
 *     integral = clamp(integral + i_factor·e, integral_min, integral_max)
 *                unless the last output was clamped at a limit and e pushes further
 *                that way (conditional integration; not with back-calculation)
 *     total  = P + D + floor(integral / 2^integral_shift_down)
 *     output = clamp(floor((total + half) / 2^sum_shift), output_min, output_max)
 *
 * with the shifts of the scaling in force (see ::pid_params_t). half is
 * 2^(sum_shift−1) (0 when the shift is 0): round half up. With
 * back-calculation the integral then also moves by floor(x·tracking_factor
 * / 2^16)·2^integral_shift_down, where x = clamp(t, output limits in sum
 * units) − t, limited to ±2^30, and t is the total with P + D limited to
 * ±2^30 (which changes no output). In manual mode the output is the manual
 * value and the integral is set to what makes the automatic total equal it.
 * The first step after pid_set_params() is computed with the old gains (see
 * pid_set_params()).
 *
 * **Scaling and overflow.** Inputs are int16 counts, so differences span
 * ±65535 and each product of a factor (0..32767) with one is below 2^31.
 * |integral| <= 2^29. When |P + D| reaches 2^30, no integral can bring the
 * total back into the output range, so the step returns the limit by sign;
 * when |i_factor·e| reaches 2^30, the integral goes to the limit by sign.
 * Every other sum stays below 2^31, so the output is the exact-integer
 * formula above for every input and parameter set, with 16-bit or 32-bit
 * `int`. Layouts with weights, the filter or back-calculation form P + D in
 * int64 (so a c·r derivative may use 33 bits) and the rest in int32. With
 * WIDE_INTEGRAL the integral is within 2^29·2^INTEGRAL_SHIFT_DOWN <= 2^61 and
 * is added to and clamped in int64 (in 48 bits by the assembly kernel, which
 * runs the layouts shifted by 8 or 16, where |integral| < 2^46); shifted into
 * the sum it is within 2^29 again. The derivative filter's state is 16 bits finer than the sum, in
 * int32 and a 16-bit fraction.
 *
 * @param state       Initialised controller state.
 * @param setpoint    Desired value r, in measurement counts.
 * @param measurement Process value y(n), in measurement counts.
 * @return Controller output, in output_min..output_max.
 */

/**
 * @fn pid_status_t pid_set_params(pid_state_t *state, const pid_params_t *params)
 * @brief Change the parameters without a jump in the output.
 *
 * The next pid_step() is the one at which the change takes effect: it
 * outputs what the old gains give at its inputs, all of P, I and D (and the
 * old filter and tracking factors), within the new output and integral
 * limits. After it the integral takes over the change of the proportional
 * term at those inputs, so the new gains act from the step after on without
 * a jump. The integral keeps its value otherwise: it is in output units, so
 * a new I gain does not rescale it. The derivative history and the mode are
 * kept; in manual mode the tracking integral follows the new parameters at
 * once. Several calls before a step: the old gains are those of the last
 * output. Where the layout's scaling is fixed, parameters of another scaling
 * return PID_ERROR_SCALING and change nothing. Elsewhere the new scaling
 * comes with them: the step of the change runs the old gains in the old
 * scaling, within the new integral limits taken into its units (inwards),
 * then moves the integral and the filter's state into the new units
 * (floored) before the integral takes over the P change, both P terms in the
 * new sum's units. That step works on the state in place, with the new
 * parameters kept on the stack meanwhile.
 *
 * **Scaling and overflow.** The correction is formed like the P term, limited
 * to ±2^30, and the integral clamped to the new limits, so any parameters are
 * safe.
 *
 * @param state  Initialised controller state.
 * @param params New parameters, normalised as by pid_init().
 * @return PID_OK, or PID_ERROR_SCALING.
 */

/**
 * @fn void pid_set_manual(pid_state_t *state, int16_t output)
 * @brief Switch to manual mode: pid_step() returns @p output (clamped to the
 *        output limits) and the integral tracks it, so that switching back
 *        with pid_set_automatic() causes no jump.
 *
 * Keep calling pid_step() every sample while manual, with the measurement,
 * so the controller tracks the process.
 *
 * @param state  Initialised controller state.
 * @param output Manual output value.
 */

/**
 * @brief Return to automatic mode; the next pid_step() continues from the
 *        tracked integral.
 *
 * @param state Initialised controller state.
 */
void pid_set_automatic(pid_state_t *state);

/**
 * @brief Clear the integral (AVR221's pid_Reset_Integrator()); 0, or the
 *        nearest integral limit when 0 lies outside them.
 *
 * Gains and the derivative history are kept, so the next output contains no
 * derivative kick.
 *
 * @param state Initialised controller state.
 */
void pid_reset_integrator(pid_state_t *state);

/**
 * A controller's physical gains, limits and structure, for pid_params_from_gains(): the standard form
 * u = Kp·(b·r − y + 1/Ti·∫e + Td·d(c·r − y)/dt), sampled every T seconds.
 */
typedef struct {
    float kp;             /**< Kp, >= 0 (a reverse-acting loop needs a reverse-acting layout). */
    float ti;             /**< Ti in seconds; 0: no integral action. */
    float td;             /**< Td in seconds; 0: no derivative action. */
    float sample_period;  /**< T in seconds, >= 1e-5. */
    float b;              /**< Setpoint weight of P, 0..1; where the layout compiles it in, that value. */
    float c;              /**< Setpoint weight of D, likewise. */
    float n;              /**< The derivative filter's time constant is Td/N; > 0 where the layout filters,
                               else 0. */
    float tt;             /**< Back-calculation's tracking time in seconds, >= T, where the layout tracks
                               (0 stands for Ti in a PI), else 0. */
    int16_t output_min;   /**< Lowest output, below output_max. */
    int16_t output_max;
    int16_t max_i_term;   /**< AVR221's MAX_I_TERM in output counts; 0: what the integral can need. */
    int16_t input_min;    /**< The measurement's range, for b < 1; both 0: int16's. */
    int16_t input_max;
    uint8_t allow_coarse; /**< 1: accept a factor more than 1 % off. */
} pid_gains_t;

/**
 * @fn pid_status_t pid_params_from_gains(pid_params_t *params, const pid_gains_t *gains)
 * @brief Compute a controller's parameters from its physical gains, on the device: the integers
 *        `avrpid gen` writes for the same values, bit for bit.
 *
 * Where the layout's scaling is run-time data it chooses the scaling as the generator does: every
 * term's finest factor (15 significant bits) at the finest sum that the integral limits allow. Where
 * it is fixed it quantises at the compiled scaling. The result goes to pid_init() or, bumplessly, to
 * pid_set_params(). Integer arithmetic only: the floats are taken apart, not computed with. It is
 * in pid_gains.c: compile that beside pid.c where a firmware calls it.
 *
 * **Scaling and overflow.** Every ratio is formed exactly in 224-bit integers and rounded once, half up;
 * no intermediate result is rounded, and every shift is bounded by the bit lengths checked first.
 *
 * @param params Where the parameters go; untouched unless the result is PID_OK.
 * @param gains  The gains, limits and structure.
 * @return PID_OK, or the PID_ERROR_* that names the first field the layout cannot take.
 */

/* The layout-specific functions, declared for each layout of pid_config.h. */
#define PID_DECLARE_LAYOUT_FUNCTIONS(k)                                                 \
    void pid_init_l##k(pid_state_t *state, const pid_params_t *params);                 \
    int16_t pid_step_l##k(pid_state_t *state, int16_t setpoint, int16_t measurement); \
    pid_status_t pid_set_params_l##k(pid_state_t *state, const pid_params_t *params);   \
    void pid_set_manual_l##k(pid_state_t *state, int16_t output);                       \
    pid_status_t pid_params_from_gains_l##k(pid_params_t *params, const pid_gains_t *gains)
PID_DECLARE_LAYOUT_FUNCTIONS(0);
#if PID_LAYOUT_COUNT > 1
PID_DECLARE_LAYOUT_FUNCTIONS(1);
#endif
#if PID_LAYOUT_COUNT > 2
PID_DECLARE_LAYOUT_FUNCTIONS(2);
#endif
#if PID_LAYOUT_COUNT > 3
PID_DECLARE_LAYOUT_FUNCTIONS(3);
#endif

#ifdef __cplusplus
}
#endif

#endif /* !__ASSEMBLER__ */

#endif /* AVRPID_PID_H */
