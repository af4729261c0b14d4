/**
 * @file pid.c
 * @brief Portable C implementation of pid.h. Specification: avrpid.model.
 */
#include <stddef.h>

#include "pid.h"

/* AVR cores with MUL run pid_step from pid_step_avr.S unless PID_PORTABLE_C is defined. */
#if defined(__AVR_HAVE_MUL__) && !defined(PID_PORTABLE_C)
#define PID_ASSEMBLY_STEP 1
#else
#define PID_ASSEMBLY_STEP 0
#endif

/*
 * One implementation-defined behaviour is relied on, and it holds on every gcc
 * and clang target: >> of a negative value is an arithmetic shift. Compile
 * failure here is better than a silently different result.
 */
typedef char pid_requires_arithmetic_shift[((int32_t)-256 >> 7) == -2 ? 1 : -1];

#if PID_ASSEMBLY_STEP
/* pid_step_avr.S addresses the state by these offsets (its #defines at the top). */
#define PID_REQUIRE_OFFSET(type, field, offset) \
    typedef char pid_requires_##type##_##field[offsetof(type, field) == (offset) ? 1 : -1]
PID_REQUIRE_OFFSET(pid_params_t, p_factor, 0);
PID_REQUIRE_OFFSET(pid_params_t, i_factor, 2);
PID_REQUIRE_OFFSET(pid_params_t, d_factor, 4);
PID_REQUIRE_OFFSET(pid_params_t, output_min, 6);
PID_REQUIRE_OFFSET(pid_params_t, output_max, 8);
PID_REQUIRE_OFFSET(pid_params_t, max_i_term, 10);
PID_REQUIRE_OFFSET(pid_state_t, params, 0);
PID_REQUIRE_OFFSET(pid_state_t, integral, 14);
PID_REQUIRE_OFFSET(pid_state_t, integral_min, 18);
PID_REQUIRE_OFFSET(pid_state_t, total_below_min, 22);
PID_REQUIRE_OFFSET(pid_state_t, total_above_max, 26);
PID_REQUIRE_OFFSET(pid_state_t, last_measurement, 30);
PID_REQUIRE_OFFSET(pid_state_t, has_last_measurement, 32);
#else

/*
 * Stops gcc from carrying values loaded before this point past it. Without it,
 * avr-gcc keeps the 32-bit integral limits live through the P and D
 * multiplies and spills them to the stack. It changes no result.
 */
#if defined(__GNUC__)
#define PID_COMPILER_BARRIER() __asm__ __volatile__("" ::: "memory")
#else
#define PID_COMPILER_BARRIER() ((void)0)
#endif

/* Top byte of a two's complement int32: its sign and the seven bits below. */
static uint8_t top_byte(uint32_t value)
{
    return (uint8_t)(value >> 24);
}

/* value within [−2^29, 2^29): its top byte, read as signed, is −32..31, so adding 32 leaves 0..63. */
static uint8_t within_2_29(int32_t value)
{
    return (uint8_t)((uint8_t)(top_byte((uint32_t)value) + 0x20u) < 0x40u);
}

/*
 * factor·value for factor 0..32767 and |value| <= 65535: below 2^31, so exact.
 * The zero-extended factor lets avr-gcc use its 16×32 helper (__muluhisi3)
 * rather than a full 32×32 multiply.
 */
static int32_t multiply_factor(int16_t factor, int32_t value)
{
    return (int32_t)(uint16_t)factor * value;
}

#endif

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

    state->integral_min = -own->max_i_term;
    state->total_below_min = (int32_t)own->output_min * PID_SCALING_FACTOR - PID_SCALING_FACTOR / 2;
    state->total_above_max = (int32_t)own->output_max * PID_SCALING_FACTOR + PID_SCALING_FACTOR / 2;
    state->integral = 0;
    state->last_measurement = 0;
    state->has_last_measurement = 0;
}

#if !PID_ASSEMBLY_STEP
/*
 * Bounds behind every step below (factors are 0..32767, M = max_i_term <=
 * 2^28, and each product of a factor with e or Δy is below 2^31):
 * - an increment outside ±2^29 outweighs any |integral| <= M, so the clamped
 *   integral is ±M by the increment's sign; inside, the sum stays below 2^30.
 * - P·e + D·Δy overflowing int32, or outside ±2^29, is more than any
 *   integral can pull back into the int16 output range, so the output is the
 *   limit by its sign; inside, adding the integral stays below 2^30.
 * So every value below is exact and the result equals the model's formula.
 */
int16_t pid_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    /* Both differences span ±65535, so they are formed in int32, never in int. */
    int32_t error = (int32_t)setpoint - measurement;
    /* On the first step y(n−1) is unknown; a zero difference avoids AVR221's derivative kick. */
    int32_t measurement_fall = state->has_last_measurement ? (int32_t)state->last_measurement - measurement : 0;
    int32_t increment = multiply_factor(params->i_factor, error);
    int32_t proportional;
    int32_t derivative;
    uint32_t p_d;
    int32_t integral;
    int32_t total;

    state->last_measurement = measurement;
    state->has_last_measurement = 1;

    if (within_2_29(increment)) {
        integral = clamp_int32(state->integral + increment, state->integral_min, params->max_i_term);
    } else {
        integral = (increment < 0) ? state->integral_min : params->max_i_term;
    }
    state->integral = integral;
    PID_COMPILER_BARRIER();

    proportional = multiply_factor(params->p_factor, error);
    derivative = multiply_factor(params->d_factor, measurement_fall);
    /* A wrapping sum: it overflowed exactly when both terms share a sign that the sum lacks. */
    p_d = (uint32_t)proportional + (uint32_t)derivative;
    if ((top_byte((uint32_t)proportional) ^ top_byte(p_d)) & (top_byte((uint32_t)derivative) ^ top_byte(p_d)) & 0x80u) {
        return (proportional < 0) ? params->output_min : params->output_max;
    }
    /* No overflow, so the sum is representable and the conversion exact. */
    total = (top_byte(p_d) & 0x80u) ? -(int32_t)(~p_d) - 1 : (int32_t)p_d;
    if (!within_2_29(total)) {
        return (total < 0) ? params->output_min : params->output_max;
    }
    total += integral;
    if (total < state->total_below_min) {
        return params->output_min;
    }
    if (total >= state->total_above_max) {
        return params->output_max;
    }
    /*
     * floor((total + 64) / 128) now lies within the int16 output limits. It is
     * formed as floor(·/256)·2 plus bit 7, because avr-gcc turns a 32-bit >> 7
     * into a seven-pass loop but >> 8 into byte moves.
     */
    total += PID_SCALING_FACTOR / 2;
    return (int16_t)((int16_t)(total >> 8) * 2 + ((uint8_t)total >> 7));
}
#endif /* !PID_ASSEMBLY_STEP */

void pid_reset_integrator(pid_state_t *state)
{
    state->integral = 0;
}
