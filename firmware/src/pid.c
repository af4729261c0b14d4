/**
 * @file pid.c
 * @brief Portable C implementation of pid.h. Specification: avrpid.model.
 */
#include "pid.h"

/*
 * One implementation-defined behaviour is relied on, and it holds on every gcc
 * and clang target: >> of a negative value is an arithmetic shift. Compile
 * failure here is better than a silently different result.
 */
typedef char pid_requires_arithmetic_shift[((int32_t)-256 >> 7) == -2 ? 1 : -1];

/*
 * value within [−2^29, 2^29), decided on the top byte alone: the top byte of
 * such a value, read as signed, is −32..31, so adding 32 leaves 0..63.
 */
static uint8_t within_2_29(int32_t value)
{
    uint8_t top = (uint8_t)((uint32_t)value >> 24);

    return (uint8_t)((uint8_t)(top + 0x20u) < 0x40u);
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

/* a − b = 2·half + odd, with odd 0 or 1: a difference of two int16 needs 17 bits. */
typedef struct {
    int16_t half;
    uint8_t odd;
} split_difference_t;

/*
 * Formed in 16-bit arithmetic, not by halving an int32 difference: gcc loses
 * track of the narrow operand through that shift and falls back to a 32×32
 * multiply (__mulsi3) where a 16×16→32 one (__mulhisi3) will do.
 */
static split_difference_t split_difference(int16_t a, int16_t b)
{
    split_difference_t result;
    uint8_t a_low = (uint8_t)a & 1u;
    uint8_t b_low = (uint8_t)b & 1u;

    /* (a >> 1) − (b >> 1) spans ±32767, and the borrow keeps it >= −32768: no int16 overflow. */
    result.half = (int16_t)((a >> 1) - (b >> 1) - (a_low < b_low));
    result.odd = (uint8_t)(a_low ^ b_low);
    return result;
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

/*
 * Bounds behind every step below (P, I, D are factors 0..32767, M is
 * max_i_term <= 2^28, and a product of a factor and a half difference is
 * below 2^30 in magnitude):
 * - integral_half outside ±2^29 means |i_factor·e| >= 2^30 − 2^15 > 2M, so the
 *   clamped integral is ±M by its sign; inside, the sum stays below 2^31.
 * - p_d_half outside ±2^29 means |P·e + D·Δy| >= 2^30 − 2^16, which no
 *   integral can pull back into the int16 output range; inside, the total
 *   stays below 2^31.
 * So every int32 below is exact and the result equals the model's formula.
 */
int16_t pid_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    split_difference_t error = split_difference(setpoint, measurement);
    /* On the first step y(n−1) is unknown; a zero difference avoids AVR221's derivative kick. */
    split_difference_t measurement_fall;
    int32_t integral_half = (int32_t)params->i_factor * error.half;
    int32_t p_d_half;
    uint16_t odd_share;
    int32_t integral;
    int32_t total;

    if (!state->has_last_measurement) {
        state->last_measurement = measurement;
        state->has_last_measurement = 1;
    }
    measurement_fall = split_difference(state->last_measurement, measurement);
    state->last_measurement = measurement;

    if (within_2_29(integral_half)) {
        integral = state->integral + integral_half + integral_half;
        if (error.odd) {
            integral += params->i_factor;
        }
        integral = clamp_int32(integral, -params->max_i_term, params->max_i_term);
    } else {
        integral = (integral_half < 0) ? -params->max_i_term : params->max_i_term;
    }
    state->integral = integral;

    p_d_half = (int32_t)params->p_factor * error.half + (int32_t)params->d_factor * measurement_fall.half;
    if (!within_2_29(p_d_half)) {
        return (p_d_half < 0) ? params->output_min : params->output_max;
    }
    /* The odd bits' share fits uint16 (<= 2·32767); summing it there keeps the factors 16-bit. */
    odd_share = 0;
    if (error.odd) {
        odd_share = (uint16_t)params->p_factor;
    }
    if (measurement_fall.odd) {
        odd_share = (uint16_t)(odd_share + (uint16_t)params->d_factor);
    }
    total = p_d_half + p_d_half + integral + (int32_t)odd_share;
    /*
     * Round half up: floor((total + 64) / 128), as floor(·/256)·2 plus bit 7, because
     * avr-gcc turns a 32-bit >> 7 into a seven-pass loop but >> 8 into byte moves.
     */
    total += PID_SCALING_FACTOR / 2;
    total = (total >> 8) * 2 + (int32_t)((uint8_t)total >> 7);
    return (int16_t)clamp_int32(total, params->output_min, params->output_max);
}

void pid_reset_integrator(pid_state_t *state)
{
    state->integral = 0;
}
