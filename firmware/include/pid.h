/**
 * @file pid.h
 * @brief avrpid: fixed-point discrete PID controller (AVR221 algorithm, defects fixed).
 *
 * The controller computes, once per sample period T,
 *
 *     u(n) = Kp·e(n) + Ki·Σe(k) + Kd·(y(n−1) − y(n))
 *
 * with every gain held as a factor scaled by ::PID_SCALING_FACTOR (128), as in
 * Atmel's application note AVR221. The factors are normally produced by
 * `avrpid gen`, which writes `pid_config.h` with a ::pid_params_t initialiser.
 *
 * The file is portable C99 (fixed-width types only, no floating point, no
 * target headers) and is compiled unchanged for the host tests and for AVR.
 * The Python module `avrpid.model` is the executable specification: this code
 * matches it bit for bit for every int16 input and every accepted parameter.
 */
#ifndef AVRPID_PID_H
#define AVRPID_PID_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Version of the API and parameter layout; `pid_config.h` checks it. */
#define PID_API_VERSION 1

/** Every factor is the physical gain times 2^PID_SCALING_SHIFT. */
#define PID_SCALING_SHIFT 7
/** 2^PID_SCALING_SHIFT, AVR221's SCALING_FACTOR. */
#define PID_SCALING_FACTOR 128

/** Largest accepted factor. pid_init() treats a negative factor as 0. */
#define PID_FACTOR_MAX INT16_MAX

/**
 * Largest accepted integral limit, in 1/128 output units (2^28, that is
 * 2^21 output units, far beyond any int16 output). Any larger
 * ::pid_params_t::max_i_term is lowered to this by pid_init(). The bound is
 * what lets pid_step() work in int32 without saturating arithmetic.
 */
#define PID_MAX_I_TERM_LIMIT 0x10000000L

/** Controller parameters. Initialise from `PID_PARAMS_INIT` in `pid_config.h`. */
typedef struct {
    int16_t p_factor;    /**< round(128·Kp), 0..PID_FACTOR_MAX. */
    int16_t i_factor;    /**< round(128·Kp·T/Ti), 0..PID_FACTOR_MAX; 0 disables integration. */
    int16_t d_factor;    /**< round(128·Kp·Td/T), 0..PID_FACTOR_MAX; 0 disables derivative. */
    int16_t output_min;  /**< Lowest output value. */
    int16_t output_max;  /**< Highest output value, >= output_min. */
    int32_t max_i_term;  /**< Limit of |integral|, 1/128 output units, 0..PID_MAX_I_TERM_LIMIT. */
} pid_params_t;

/**
 * Controller state. Treat as opaque: it holds a normalised copy of the
 * parameters and limits derived from them once, in pid_init(), so that
 * pid_step() does not recompute them every sample.
 */
typedef struct {
    pid_params_t params;           /**< Parameters as normalised by pid_init(). */
    int32_t integral;              /**< Σ i_factor·e(k), clamped to ±max_i_term. */
    int32_t integral_min;          /**< −max_i_term. */
    int32_t total_below_min;       /**< Sums below this round under output_min: 128·output_min − 64. */
    int32_t total_above_max;       /**< Sums at or above this round over output_max: 128·output_max + 64. */
    int16_t last_measurement;      /**< y(n−1), valid when has_last_measurement is 1. */
    uint8_t has_last_measurement;  /**< 0 until the first pid_step() after pid_init(). */
} pid_state_t;

/**
 * @brief Initialise a controller: copy and normalise @p params, clear the
 *        integral and forget the previous measurement.
 *
 * Normalisation makes every representable ::pid_params_t safe: negative
 * factors become 0, max_i_term is clamped to 0..PID_MAX_I_TERM_LIMIT, and an
 * output_max below output_min is raised to output_min. The generator never
 * emits such values; this only guards hand-written parameters.
 *
 * Calling it again is how gains are changed in this version; it restarts the
 * integral from 0 and suppresses the derivative on the next step.
 *
 * @param state  Controller state to initialise; must not be NULL.
 * @param params Parameters to copy; the caller may discard them afterwards.
 */
void pid_init(pid_state_t *state, const pid_params_t *params);

/**
 * @brief Run one sample of the controller.
 *
 * With e = setpoint − measurement and Δy = y(n−1) − measurement (0 on the
 * first step after pid_init()), the integral and output are, exactly,
 *
 *     integral = clamp(integral + i_factor·e, −max_i_term, +max_i_term)
 *     output   = clamp(floor((p_factor·e + integral + d_factor·Δy + 64) / 128),
 *                      output_min, output_max)
 *
 * The integral is updated before the output is formed, as in AVR221.
 *
 * **Scaling and overflow.** Inputs are int16 counts; factors are Q8.7 gains
 * (value/128). e and Δy span ±65535, one bit more than int16, so each is
 * split as 2·half + odd and multiplied 16×16→32 (|factor·half| < 2^30).
 * When |P·e + D·Δy| reaches about 2^30, no integral (|integral| <= 2^28) can
 * bring the sum back into the output range, so the step returns the limit by
 * sign; likewise the integral saturates by sign when |i_factor·e| is that
 * large. Every other sum stays below 2^31. The output therefore equals the
 * exact-integer formula above for every int16 input and every parameter set,
 * and no intermediate overflows, with 16-bit or 32-bit `int`. The division
 * by 128 is a rounding shift (round half up), never a truncating `/`.
 *
 * @param state       Initialised controller state.
 * @param setpoint    Desired value, in measurement counts.
 * @param measurement Process value y(n), in measurement counts.
 * @return Controller output, in output_min..output_max.
 */
int16_t pid_step(pid_state_t *state, int16_t setpoint, int16_t measurement);

/**
 * @brief Clear the integral (AVR221's pid_Reset_Integrator()).
 *
 * Gains and the derivative history are kept, so the next output contains no
 * derivative kick.
 *
 * @param state Initialised controller state.
 */
void pid_reset_integrator(pid_state_t *state);

#ifdef __cplusplus
}
#endif

#endif /* AVRPID_PID_H */
