/**
 * @file pid.c
 * @brief Portable C implementation of pid.h. Specification: avrpid.model.
 *
 * pid_step() has two C forms, chosen by the layout in pid_config.h: an int32
 * one for the layouts the assembly kernel also covers (these must be fast on
 * cores without MUL), and one for weights, the filter and back-calculation,
 * which forms P + D in int64, where exactness is simplest to show. The manual
 * mode and gain-change step, pid_step_special(), follows the same split.
 */
#include <stddef.h>

#include "pid.h"

/*
 * Two implementation-defined behaviours are relied on, and they hold on every
 * gcc and clang target: >> of a negative value is an arithmetic shift, and an
 * unsigned value beyond a signed type's range converts modulo 2^N (scale_up and
 * the kernel layouts' 16×16-bit products and output). Compile failure here is
 * better than a silently different result.
 */
typedef char pid_requires_arithmetic_shift[((int32_t)-256 >> 7) == -2 && ((int64_t)-256 >> 7) == -2 &&
                                           (int32_t)(uint32_t)0xFFFFFFFFu == -1 &&
                                           (int16_t)(uint16_t)0xFFFFu == -1 ? 1 : -1];

#if PID_REVERSE_ACTING
#define PID_DIRECTION(value) (-(value))
#else
#define PID_DIRECTION(value) (value)
#endif

/*
 * The C pid_step's helpers are inlined where gcc would otherwise call them: there a call costs more
 * than the body. Where the assembly kernel is pid_step, only the mode-change step uses them, and
 * size matters more: one copy of each.
 */
#if defined(__GNUC__) && !PID_ASSEMBLY_STEP
#define PID_STEP_INLINE __attribute__((always_inline)) inline
#elif defined(__GNUC__)
#define PID_STEP_INLINE __attribute__((noinline))
#else
#define PID_STEP_INLINE
#endif

#define PID_HALF_STEP (((int32_t)1 << PID_SUM_SHIFT) >> 1)
/* 2^30: a P + D or an increment this large outweighs any integral (|integral| <= 2^29). */
#define PID_DECISIVE (PID_INTEGRAL_LIMIT * 2)

#if PID_ASSEMBLY_STEP
/* pid_step_avr.S addresses the state by these offsets (its #defines at the top). */
#define PID_REQUIRE_OFFSET(type, field, offset) \
    typedef char pid_requires_##type##_##field[offsetof(type, field) == (offset) ? 1 : -1]
PID_REQUIRE_OFFSET(pid_params_t, p_factor, 0);
PID_REQUIRE_OFFSET(pid_params_t, i_factor, 2);
PID_REQUIRE_OFFSET(pid_params_t, d_factor, 4);
PID_REQUIRE_OFFSET(pid_params_t, output_min, 6);
PID_REQUIRE_OFFSET(pid_params_t, output_max, 8);
PID_REQUIRE_OFFSET(pid_params_t, integral_min, 10);
PID_REQUIRE_OFFSET(pid_params_t, integral_max, 14);
PID_REQUIRE_OFFSET(pid_state_t, integral, 18);
PID_REQUIRE_OFFSET(pid_state_t, last_measurement, 30);
PID_REQUIRE_OFFSET(pid_state_t, manual_output, 32);
PID_REQUIRE_OFFSET(pid_state_t, retune_p_factor, 34);
PID_REQUIRE_OFFSET(pid_state_t, flags, 36);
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

static int16_t factor_in_range(int16_t factor)
{
    return (factor < 0) ? (int16_t)0 : factor;
}

#if !PID_KERNEL_LAYOUT
static int64_t clamp_int64(int64_t value, int64_t low, int64_t high)
{
    if (value < low) {
        return low;
    }
    if (value > high) {
        return high;
    }
    return value;
}

/* value·2^shift for any sign (<< of a negative value would be undefined), without a 64-bit multiply. */
static int64_t scale_up(int64_t value, int shift)
{
    return (int64_t)((uint64_t)value << shift);
}
#endif

static int32_t clamp_integral(const pid_state_t *state, int32_t value)
{
    return clamp_int32(value, state->params.integral_min, state->params.integral_max);
}

#if !PID_KERNEL_LAYOUT
/*
 * factor·value for factor 0..32767 and |value| <= 65535: below 2^31, so exact.
 * The zero-extended factor lets avr-gcc use its 16×32 helper (__muluhisi3)
 * rather than a full 32×32 (or, worse, 64×64) multiply.
 */
static int32_t multiply_factor(int16_t factor, int32_t value)
{
    return (int32_t)(uint16_t)factor * value;
}
#endif

/* Top byte of a two's complement int32: its sign and the seven bits below. */
static uint8_t top_byte(uint32_t value)
{
    return (uint8_t)(value >> 24);
}

/* value within [−2^30, 2^30): its top byte, read as signed, is −64..63, so adding 64 leaves 0..127. */
static uint8_t within_2_30(int32_t value)
{
    return (uint8_t)((uint8_t)(top_byte((uint32_t)value) + 0x40u) < 0x80u);
}

/*
 * clamp(integral + increment, limits) for |integral| <= 2^29 and any int32 increment: one outside
 * ±2^30 takes the integral to the limit by its sign; inside, the sum stays below 2^31.
 */
static int32_t integrate(const pid_params_t *params, int32_t integral, int32_t increment)
{
    if (within_2_30(increment)) {
        return clamp_int32(integral + increment, params->integral_min, params->integral_max);
    }
    return (increment < 0) ? params->integral_min : params->integral_max;
}

#if PID_KERNEL_LAYOUT && !PID_ASSEMBLY_STEP && PID_INTEGRAL_ACTION
/*
 * integrate() for an integral already within the limits: only the limit on the increment's side can
 * be crossed, so one limit is read and compared, not two.
 */
static int32_t integrate_within(const pid_params_t *params, int32_t integral, int32_t increment)
{
    if (!within_2_30(increment)) {
        return (increment < 0) ? params->integral_min : params->integral_max;
    }
    integral += increment;
    if (increment < 0) {
        return (integral < params->integral_min) ? params->integral_min : integral;
    }
    return (integral > params->integral_max) ? params->integral_max : integral;
}
#endif

/*
 * clamp(integral + value·2^PID_INTEGRAL_SHIFT_DOWN, limits) for |value| <= 2^30: a shifted value of
 * 2^30 or more outweighs any integral (|integral| <= 2^29), so it goes to the limit by its sign.
 */
#if PID_KERNEL_LAYOUT || PID_ANTI_WINDUP == PID_ANTI_WINDUP_BACK_CALCULATION
static int32_t integrate_scaled(const pid_params_t *params, int32_t integral, int32_t value)
{
#if PID_INTEGRAL_SHIFT_DOWN
    const int32_t decisive = (int32_t)1 << (30 - PID_INTEGRAL_SHIFT_DOWN);

    if (value >= decisive) {
        return params->integral_max;
    }
    if (value <= -decisive) {
        return params->integral_min;
    }
    return integrate(params, integral, value * ((int32_t)1 << PID_INTEGRAL_SHIFT_DOWN));
#else
    return integrate(params, integral, value);
#endif
}
#endif

#if PID_KERNEL_LAYOUT
/* clamp(a + b, ±2^30) for any int32 a and b, exactly: a wrapped sum that lost its sign is beyond it. */
PID_STEP_INLINE static int32_t limited_sum(int32_t a, int32_t b)
{
    uint32_t sum = (uint32_t)a + (uint32_t)b;

    if ((top_byte((uint32_t)a) ^ top_byte(sum)) & (top_byte((uint32_t)b) ^ top_byte(sum)) & 0x80u) {
        return (a < 0) ? -PID_DECISIVE : PID_DECISIVE;
    }
    {
        /* No overflow, so the sum is representable and the conversion exact. */
        int32_t exact = (top_byte(sum) & 0x80u) ? -(int32_t)(~sum) - 1 : (int32_t)sum;

        if (!within_2_30(exact)) {
            return (exact < 0) ? -PID_DECISIVE : PID_DECISIVE;
        }
        return exact;
    }
}

/*
 * A difference of two int16 values as the kernel holds it: its low 16 bits, wrapped, and its sign,
 * the 17th bit. avr-gcc multiplies a genuine 16-bit operand with four MULs (__umulhisi3), where the
 * low half of an int32 would take its 16×32 helper with six.
 */
typedef struct {
    uint16_t low;
    uint8_t negative;
} pid_difference_t;

/* s·(minuend − subtrahend), with s = −1 for reverse action: the subtraction the other way round. */
PID_STEP_INLINE static pid_difference_t directed_difference(int16_t minuend, int16_t subtrahend)
{
    pid_difference_t difference;

#if PID_REVERSE_ACTING
    difference.low = (uint16_t)((uint16_t)subtrahend - (uint16_t)minuend);
    difference.negative = (uint8_t)(subtrahend < minuend);
#else
    difference.low = (uint16_t)((uint16_t)minuend - (uint16_t)subtrahend);
    difference.negative = (uint8_t)(minuend < subtrahend);
#endif
    return difference;
}

/*
 * factor·difference for a factor 0..32767, exactly (below 2^31): a negative difference is its low
 * bits minus 2^16, so the product is the unsigned one minus factor·2^16, modulo 2^32.
 */
PID_STEP_INLINE static int32_t multiply_difference(int16_t factor, pid_difference_t difference)
{
    uint32_t product = (uint32_t)(uint16_t)factor * difference.low;

    if (difference.negative) {
        product -= (uint32_t)(uint16_t)factor << 16;
    }
    return (int32_t)product;
}

/* The P term of a kernel layout (b of 0 or 1) for e = s·(r − y), exactly: below 2^31 in magnitude. */
PID_STEP_INLINE static int32_t kernel_proportional(int16_t p_factor, pid_difference_t error, int16_t measurement)
{
#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ONE
    (void)measurement;
    return multiply_difference(p_factor, error) >> PID_P_SHIFT_DOWN;
#else
    (void)error;
    return multiply_difference(p_factor, directed_difference(0, measurement)) >> PID_P_SHIFT_DOWN;
#endif
}

/* The D term of a kernel layout from the history (0 on the first step), exactly: below 2^31. */
PID_STEP_INLINE static int32_t kernel_derivative(const pid_state_t *state, int16_t measurement)
{
#if PID_DERIVATIVE_ACTION
    /* On the first step y(n−1) is unknown; a zero difference avoids AVR221's derivative kick. */
    int16_t last = (state->flags & PID_FLAG_HAS_LAST) ? state->last_measurement : measurement;

    return multiply_difference(state->params.d_factor, directed_difference(last, measurement)) >> PID_D_SHIFT_DOWN;
#else
    (void)state;
    (void)measurement;
    return 0;
#endif
}
#endif

#if !PID_ASSEMBLY_STEP && PID_ANTI_WINDUP == PID_ANTI_WINDUP_CLAMP && PID_INTEGRAL_ACTION
#if PID_KERNEL_LAYOUT
/*
 * Conditional integration: is e pushing an output that the last step clamped further into its
 * limit? e = 0 counts as positive here, which changes nothing: it would integrate nothing.
 */
static uint8_t pushes_further(uint8_t flags, pid_difference_t error)
{
    return (uint8_t)(flags & (error.negative ? PID_FLAG_BELOW_MIN : PID_FLAG_ABOVE_MAX));
}
#else
/* Conditional integration: is e pushing an output that the last step clamped further into its limit? */
static uint8_t pushes_further(uint8_t flags, int32_t error)
{
    return (uint8_t)(((flags & PID_FLAG_ABOVE_MAX) && error > 0) || ((flags & PID_FLAG_BELOW_MIN) && error < 0));
}
#endif
#endif

#if !PID_KERNEL_LAYOUT
/* The P term of the model at (setpoint, measurement), exactly: below 2^31 in magnitude. */
static int64_t proportional_term(const pid_params_t *params, int16_t setpoint, int16_t measurement)
{
#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ONE
    int64_t raw = multiply_factor(params->p_factor, (int32_t)setpoint - measurement);
#elif PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO
    int64_t raw = -(int64_t)multiply_factor(params->p_factor, measurement);

    (void)setpoint;
#else
    int64_t raw = (int64_t)multiply_factor(params->p_setpoint_factor, setpoint) -
                  multiply_factor(params->p_factor, measurement);
#endif

    return PID_DIRECTION(raw) >> PID_P_SHIFT_DOWN;
}

#if PID_DERIVATIVE_FILTER || PID_ANTI_WINDUP == PID_ANTI_WINDUP_BACK_CALCULATION
/*
 * floor(value·fraction / 2^16) for |value| <= 2^31 − 1 and fraction 0..65535, without a 64-bit
 * multiply: value = high·2^16 + low with low 0..65535, and the low part's share is non-negative,
 * so the floor splits. The result lies between 0 and value.
 */
static int32_t scale_by_fraction(int32_t value, uint16_t fraction)
{
    int16_t high = (int16_t)(value >> 16);
    uint16_t low = (uint16_t)((uint32_t)value & 0xFFFFu);

    return (int32_t)high * fraction + (int32_t)(((uint32_t)low * fraction) >> 16);
}
#endif

/* P + D of the model, exactly, in int64; updates the filter and the input history. */
static int64_t proportional_derivative(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    int64_t derivative;

    if (!(state->flags & PID_FLAG_HAS_LAST)) {
#if PID_SETPOINT_WEIGHT_D != PID_WEIGHT_ZERO
        state->last_setpoint = setpoint;
#endif
        state->last_measurement = measurement;
        state->flags |= PID_FLAG_HAS_LAST;
    }
#if PID_DERIVATIVE_ACTION
    /* Differences of int16 values are formed in int32: on AVR, int is 16 bits. */
    derivative = multiply_factor(params->d_factor, (int32_t)state->last_measurement - measurement);
#if PID_SETPOINT_WEIGHT_D == PID_WEIGHT_ONE
    derivative += multiply_factor(params->d_factor, (int32_t)setpoint - state->last_setpoint);
#elif PID_SETPOINT_WEIGHT_D == PID_WEIGHT_FRACTION
    derivative += multiply_factor(params->d_setpoint_factor, (int32_t)setpoint - state->last_setpoint);
#endif
    derivative = PID_DIRECTION(derivative) >> PID_D_SHIFT_DOWN;
#else
    derivative = 0;
#endif
#if PID_DERIVATIVE_FILTER
    {
        /* The filter state moves part of the way to the target, so it stays within ±(2^30 − 1). */
        int32_t target = (int32_t)clamp_int64(derivative, 1 - PID_DECISIVE, PID_DECISIVE - 1);

        state->derivative += scale_by_fraction(target - state->derivative, params->filter_factor);
        derivative = state->derivative;
    }
#endif
#if PID_SETPOINT_WEIGHT_D != PID_WEIGHT_ZERO
    state->last_setpoint = setpoint;
#endif
    state->last_measurement = measurement;
    return proportional_term(params, setpoint, measurement) + derivative;
}
#endif

static void adopt(pid_state_t *state, const pid_params_t *params)
{
    pid_params_t *own = &state->params;

    *own = *params;
    own->p_factor = factor_in_range(params->p_factor);
    own->i_factor = factor_in_range(params->i_factor);
    own->d_factor = factor_in_range(params->d_factor);
#if !PID_INTEGRAL_ACTION
    own->i_factor = 0;
#endif
#if !PID_DERIVATIVE_ACTION
    own->d_factor = 0;
#endif
#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_FRACTION
    own->p_setpoint_factor = factor_in_range(params->p_setpoint_factor);
#endif
#if PID_SETPOINT_WEIGHT_D == PID_WEIGHT_FRACTION
    own->d_setpoint_factor = factor_in_range(params->d_setpoint_factor);
#endif
    own->output_max = (params->output_max < params->output_min) ? params->output_min : params->output_max;
    own->integral_min = clamp_int32(params->integral_min, -PID_INTEGRAL_LIMIT, PID_INTEGRAL_LIMIT);
    own->integral_max = clamp_int32(params->integral_max, own->integral_min, PID_INTEGRAL_LIMIT);
    /* |limit|·2^PID_SUM_SHIFT <= 2^15·2^13: int32 holds it. */
    state->total_below_min = own->output_min * ((int32_t)1 << PID_SUM_SHIFT) - PID_HALF_STEP;
    state->total_above_max = own->output_max * ((int32_t)1 << PID_SUM_SHIFT) + PID_HALF_STEP;
}

void pid_init(pid_state_t *state, const pid_params_t *params)
{
    adopt(state, params);
    state->integral = clamp_integral(state, 0);
    state->last_measurement = 0;
    state->manual_output = state->params.output_min;
    state->retune_p_factor = 0;
    state->flags = 0;
#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_FRACTION
    state->retune_p_setpoint_factor = 0;
#endif
#if PID_SETPOINT_WEIGHT_D != PID_WEIGHT_ZERO
    state->last_setpoint = 0;
#endif
#if PID_DERIVATIVE_FILTER
    state->derivative = 0;
#endif
}

void pid_set_params(pid_state_t *state, const pid_params_t *params)
{
    /* Several changes before a step: the correction is against the gains that produced the last output. */
    if (!(state->flags & PID_FLAG_RETUNE)) {
        state->retune_p_factor = state->params.p_factor;
#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_FRACTION
        state->retune_p_setpoint_factor = state->params.p_setpoint_factor;
#endif
        state->flags |= PID_FLAG_RETUNE | PID_FLAG_SPECIAL;
    }
    adopt(state, params);
    state->integral = clamp_integral(state, state->integral);
    state->manual_output = (int16_t)clamp_int32(state->manual_output, state->params.output_min,
                                                state->params.output_max);
}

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

void pid_reset_integrator(pid_state_t *state)
{
    state->integral = clamp_integral(state, 0);
}

#if PID_KERNEL_LAYOUT
/*
 * Kernel layouts, in int32: P + D is used limited to ±2^30 and the P change of a gain change too.
 * That changes nothing: beyond it the integral goes to a limit either way (|integral| <= 2^29).
 */
int16_t pid_step_special(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;

    pid_difference_t error = directed_difference(setpoint, measurement);

    if (state->flags & PID_FLAG_RETUNE) {
        int32_t before = kernel_proportional(state->retune_p_factor, error, measurement);
        int32_t after = kernel_proportional(params->p_factor, error, measurement);

        /* |after| < 2^31, so negating it is exact. */
        state->integral = integrate_scaled(params, state->integral, limited_sum(before, -after));
        state->flags &= (uint8_t)~PID_FLAG_RETUNE;
    }
    if (state->flags & PID_FLAG_MANUAL) {
        int32_t derivative = kernel_derivative(state, measurement);
        int32_t limited = limited_sum(kernel_proportional(params->p_factor, error, measurement), derivative);
        /* Tracking: the integral that makes the automatic output equal the manual one; |wanted| < 2^31. */
        int32_t wanted = state->manual_output * ((int32_t)1 << PID_SUM_SHIFT) - limited;

        state->last_measurement = measurement;
        state->integral = integrate_scaled(params, 0, clamp_int32(wanted, -PID_DECISIVE, PID_DECISIVE));
        state->flags = PID_FLAG_HAS_LAST | PID_FLAG_MANUAL | PID_FLAG_SPECIAL;
        return state->manual_output;
    }
    state->flags &= (uint8_t)~PID_FLAG_SPECIAL;
    return pid_step(state, setpoint, measurement);
}
#else
int16_t pid_step_special(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    if (state->flags & PID_FLAG_RETUNE) {
        pid_params_t before = state->params;
        int64_t change;

        before.p_factor = state->retune_p_factor;
#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_FRACTION
        before.p_setpoint_factor = state->retune_p_setpoint_factor;
#endif
        change = proportional_term(&before, setpoint, measurement) -
                 proportional_term(&state->params, setpoint, measurement);
        state->integral = (int32_t)clamp_int64(state->integral + scale_up(change, PID_INTEGRAL_SHIFT_DOWN),
                                               state->params.integral_min, state->params.integral_max);
        state->flags &= (uint8_t)~PID_FLAG_RETUNE;
    }
    if (state->flags & PID_FLAG_MANUAL) {
        /* Tracking: the integral that makes the automatic output equal the manual one. */
        int64_t wanted = scale_up(state->manual_output, PID_SUM_SHIFT) -
                         proportional_derivative(state, setpoint, measurement);

        state->integral = (int32_t)clamp_int64(scale_up(wanted, PID_INTEGRAL_SHIFT_DOWN), state->params.integral_min,
                                               state->params.integral_max);
        state->flags = PID_FLAG_HAS_LAST | PID_FLAG_MANUAL | PID_FLAG_SPECIAL;
        return state->manual_output;
    }
    state->flags &= (uint8_t)~PID_FLAG_SPECIAL;
    return pid_step(state, setpoint, measurement);
}

#endif

#if !PID_KERNEL_LAYOUT
/*
 * Weights, the filter or back-calculation. P + D may need 33 bits, so it is formed in int64 and then
 * limited to ±2^30, which changes no output: beyond that the output is the limit by sign whatever the
 * integral (|integral| <= 2^29). Everything after that is int32 with the bounds noted.
 */
int16_t pid_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    int32_t error = PID_DIRECTION((int32_t)setpoint - measurement);
    int32_t limited;
    int32_t integral;
    int32_t total;

    if (state->flags & PID_FLAG_SPECIAL) {
        return pid_step_special(state, setpoint, measurement);
    }
    limited = (int32_t)clamp_int64(proportional_derivative(state, setpoint, measurement), -PID_DECISIVE,
                                   PID_DECISIVE);
#if PID_ANTI_WINDUP == PID_ANTI_WINDUP_BACK_CALCULATION
    integral = integrate(params, state->integral, multiply_factor(params->i_factor, error));
#elif PID_INTEGRAL_ACTION
    integral = pushes_further(state->flags, error) ? state->integral
                                                   : integrate(params, state->integral,
                                                               multiply_factor(params->i_factor, error));
#else
    integral = state->integral;
    (void)error;
#endif
    /* |limited| <= 2^30 and |integral| <= 2^29: below 2^31. */
    total = limited + (integral >> PID_INTEGRAL_SHIFT_DOWN);
#if PID_ANTI_WINDUP == PID_ANTI_WINDUP_BACK_CALCULATION
    {
        /* The output limits in the sum's units are below 2^28, so |excess| < 2^31. */
        int32_t excess = clamp_int32(total, state->total_below_min + PID_HALF_STEP,
                                     state->total_above_max - PID_HALF_STEP) - total;
        int32_t correction = scale_by_fraction(clamp_int32(excess, -PID_DECISIVE, PID_DECISIVE),
                                               params->tracking_factor);

        integral = integrate_scaled(params, integral, correction);
        state->integral = integral;
    }
#else
    state->integral = integral;
#endif
    if (total < state->total_below_min) {
        state->flags = PID_FLAG_HAS_LAST | PID_FLAG_BELOW_MIN;
        return params->output_min;
    }
    if (total >= state->total_above_max) {
        state->flags = PID_FLAG_HAS_LAST | PID_FLAG_ABOVE_MAX;
        return params->output_max;
    }
    state->flags = PID_FLAG_HAS_LAST;
    return (int16_t)((total + PID_HALF_STEP) >> PID_SUM_SHIFT);
}

#elif !PID_ASSEMBLY_STEP

/*
 * Stops gcc from carrying values loaded before this point past it: values that
 * are cheaper to read again from the state than to keep in saved registers
 * through a multiply. It changes no result.
 */
#if defined(__GNUC__)
#define PID_COMPILER_BARRIER() __asm__ __volatile__("" ::: "memory")
#else
#define PID_COMPILER_BARRIER() ((void)0)
#endif

/*
 * Bounds behind every step below (factors are 0..32767, |integral limits| <=
 * 2^29, and each product of a factor with a difference is below 2^31):
 * - an increment outside ±2^30 outweighs any integral, so the clamped
 *   integral is the limit by the increment's sign; inside, the sum stays
 *   below 2^31.
 * - P + D overflowing int32, or outside ±2^30, is more than any integral can
 *   pull back into the int16 output range (PID_SUM_SHIFT <= 13), so limiting
 *   it to ±2^30 leaves the output alone; then adding the integral stays below
 *   2^31.
 * So every value below is exact and the result equals the model's formula.
 */
int16_t pid_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    pid_difference_t error;
    int32_t sum;
    int32_t integral;

    if (state->flags & PID_FLAG_SPECIAL) {
        return pid_step_special(state, setpoint, measurement);
    }
    /*
     * The differences and the history first, so no input lives through a multiply; then D, and P
     * added to it, as the kernel does: only that sum and the error live through the next product,
     * and the clamped integral goes straight into the total.
     */
    error = directed_difference(setpoint, measurement);
    sum = kernel_derivative(state, measurement);
    state->last_measurement = measurement;
    /* P + D limited to ±2^30 leaves the output as it is: beyond that it is the limit by sign anyway. */
    sum = limited_sum(kernel_proportional(params->p_factor, error, measurement), sum);
    /* The flags and the integral are read again here rather than kept in saved registers. */
    PID_COMPILER_BARRIER();
    integral = state->integral;
#if PID_INTEGRAL_ACTION
    if (!pushes_further(state->flags, error)) {
        integral = integrate_within(params, integral, multiply_difference(params->i_factor, error));
        state->integral = integral;
    }
#endif
    PID_COMPILER_BARRIER();
    sum += integral >> PID_INTEGRAL_SHIFT_DOWN;
    /* The flags note a clamped output for the next step's conditional integration. */
#if PID_SUM_SHIFT == 7
    {
        /*
         * As the kernel does it: with the rounding half and 2^22 added, q + 2^15 is bits 7..22 of
         * the sum, and q fits int16 exactly when that sum lies in [0, 2^23); then two 16-bit
         * compares with the limits decide. |sum| <= 1.5·2^30, so nothing overflows.
         */
        uint32_t offset = (uint32_t)sum + (((uint32_t)1 << 22) + PID_HALF_STEP);
        int16_t output;

        if ((int32_t)offset < 0) {
            goto below_min;
        }
        if (offset >= ((uint32_t)1 << 23)) {
            goto above_max;
        }
        /* floor(offset / 128) as floor(·/256)·2 plus bit 7: avr-gcc shifts by 8 with byte moves. */
        output = (int16_t)(uint16_t)((uint16_t)((uint16_t)(offset >> 8) * 2u + ((uint8_t)offset >> 7)) ^ 0x8000u);
        if (output < params->output_min) {
            goto below_min;
        }
        if (output > params->output_max) {
            goto above_max;
        }
        state->flags = PID_FLAG_HAS_LAST;
        return output;
    }
#else
    if (sum < state->total_below_min) {
        goto below_min;
    }
    if (sum >= state->total_above_max) {
        goto above_max;
    }
    state->flags = PID_FLAG_HAS_LAST;
    return (int16_t)((sum + PID_HALF_STEP) >> PID_SUM_SHIFT);
#endif
below_min:
    state->flags = PID_FLAG_HAS_LAST | PID_FLAG_BELOW_MIN;
    return params->output_min;
above_max:
    state->flags = PID_FLAG_HAS_LAST | PID_FLAG_ABOVE_MAX;
    return params->output_max;
}
#endif /* PID_KERNEL_LAYOUT && !PID_ASSEMBLY_STEP */
