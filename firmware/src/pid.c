/**
 * @file pid.c
 * @brief Portable C implementation of pid.h. Specification: avrpid.model.
 */
#include "pid.h"

/*
 * Two implementation-defined behaviours are relied on, and both hold on every
 * gcc and clang target: >> of a negative value is an arithmetic shift, and
 * converting an out-of-range uint32_t to int32_t wraps modulo 2^32. Compile
 * failure here is better than a silently different result.
 */
typedef char pid_requires_arithmetic_shift[((int32_t)-256 >> 7) == -2 ? 1 : -1];
typedef char pid_requires_modular_conversion[(int32_t)(uint32_t)0xFFFFFFFFu == -1 ? 1 : -1];

static int32_t add_saturating(int32_t a, int32_t b)
{
    uint32_t sum = (uint32_t)a + (uint32_t)b;

    /* Signed overflow happened exactly when a and b share a sign the sum lacks. */
    if ((((uint32_t)a ^ sum) & ((uint32_t)b ^ sum)) & UINT32_C(0x80000000)) {
        return (a < 0) ? INT32_MIN : INT32_MAX;
    }
    return (int32_t)sum;
}

static int32_t clamp_int32(int32_t value, int32_t low, int32_t high)
{
    if (value < low) {
        return low;
    }
    if (value > high) {
        return high;
    }
    return value;
}

static int16_t non_negative(int16_t factor)
{
    return (factor < 0) ? (int16_t)0 : factor;
}

void pid_init(pid_state_t *state, const pid_params_t *params)
{
    pid_params_t *own = &state->params;

    own->p_factor = non_negative(params->p_factor);
    own->i_factor = non_negative(params->i_factor);
    own->d_factor = non_negative(params->d_factor);
    own->output_min = params->output_min;
    own->output_max = (params->output_max < params->output_min) ? params->output_min
                                                                 : params->output_max;
    own->max_i_term = clamp_int32(params->max_i_term, 0, PID_MAX_I_TERM_LIMIT);

    state->integral = 0;
    state->last_measurement = 0;
    state->has_last_measurement = 0;
}

int16_t pid_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    /* Both differences span ±65535, so they are formed in int32, never in int. */
    int32_t error = (int32_t)setpoint - measurement;
    int32_t measurement_fall = 0;
    int32_t integral;
    int32_t total;
    int32_t output;

    if (state->has_last_measurement) {
        measurement_fall = (int32_t)state->last_measurement - measurement;
    }
    state->last_measurement = measurement;
    state->has_last_measurement = 1;

    integral = add_saturating(state->integral, (int32_t)params->i_factor * error);
    integral = clamp_int32(integral, -params->max_i_term, params->max_i_term);
    state->integral = integral;

    total = add_saturating((int32_t)params->p_factor * error,
                           (int32_t)params->d_factor * measurement_fall);
    total = add_saturating(total, integral);

    /* floor((total + 64) / 128), without the overflow that adding 64 could cause. */
    output = (total >> PID_SCALING_SHIFT) + ((total >> (PID_SCALING_SHIFT - 1)) & 1);
    return (int16_t)clamp_int32(output, params->output_min, params->output_max);
}

void pid_reset_integrator(pid_state_t *state)
{
    state->integral = 0;
}
