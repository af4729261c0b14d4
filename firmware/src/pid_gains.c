/**
 * @file pid_gains.c
 * @brief pid_params_from_gains(): physical gains to a controller's parameters, on the device, exactly.
 *        Specification: avrpid.gen.gains_to_params, which the generator uses too.
 *
 * The gains arrive as single floats, but no float arithmetic is done: each float is taken apart into its
 * integer mantissa and exponent, and every factor is one ratio of products of those, rounded once. The
 * ratios are held in fixed-size unsigned integers of PID_EXACT_BYTES bytes (pid_exact.h's pid_exact_t,
 * which pid_autotune.c shares), with loops of constant bounds and no recursion, so the result is the
 * generator's integer for the same float values, bit for bit, and an analyser can bound every step.
 */
#include <stddef.h>
#include <string.h>

#include "pid.h"
#include "pid_exact.h"

/* The stages with exact_t locals stay out of line: each frame then stays within the 63 bytes that AVR
 * reaches from a pointer in one instruction, which is what keeps the code short. */
#if defined(__GNUC__)
#define GAINS_OUT_OF_LINE __attribute__((noinline))
/* The optional factors' stages: a header without their fields leaves them unused. */
#define GAINS_OPTIONAL __attribute__((noinline, unused))
#else
#define GAINS_OUT_OF_LINE
#define GAINS_OPTIONAL
#endif

/* What pid_params_from_gains() needs to know of a layout: PID_GAIN_FEATURES_OF(k) below. */
#define PID_GAINS_INTEGRAL 0x001u
#define PID_GAINS_DERIVATIVE 0x002u
#define PID_GAINS_WIDE 0x004u
#define PID_GAINS_REVERSE 0x008u
#define PID_GAINS_B_FRACTION 0x010u
#define PID_GAINS_B_ZERO 0x020u
#define PID_GAINS_C_FRACTION 0x040u
#define PID_GAINS_C_ONE 0x080u
#define PID_GAINS_FILTER 0x100u
#define PID_GAINS_TRACKING 0x200u
#define PID_GAINS_FIXED_SCALING 0x400u

/* quantise()'s result for anything at or above 2^17: more than any factor takes. */
#define QUANTISE_SATURATED 0x20000UL
/* Magnitudes of the integral's limits beyond this are refused whatever they are exactly. */
#define LIMIT_SATURATED 0x40000000L
/* The smallest float at or above 1e-5 s, the generator's shortest sample period. */
#define SAMPLE_PERIOD_MIN_BITS 0x3727C5ADUL
#define FLOAT_ONE_BITS 0x3F800000UL
#define FLOAT_MAGNITUDE 0x7FFFFFFFUL
#define FLOAT_INFINITY_BITS 0x7F800000UL

typedef pid_exact_t exact_t;

/* num / den · 2^exponent */
typedef struct {
    exact_t num;
    exact_t den;
    int16_t exponent;
} ratio_t;

/* A non-negative float as mantissa · 2^exponent. */
typedef struct {
    uint32_t mantissa;
    int16_t exponent;
} float_parts_t;

/* A float's bits as classify() leaves them: its magnitude's, 0 for ±0, and FLOAT_INFINITY_BITS for a
 * negative value, infinity or NaN. */
static uint32_t classify(uint32_t bits)
{
    if ((bits & FLOAT_MAGNITUDE) == 0) {
        return 0;
    }
    return bits >= FLOAT_INFINITY_BITS ? FLOAT_INFINITY_BITS : bits;
}

GAINS_OUT_OF_LINE static float_parts_t parts_of(uint32_t bits)
{
    float_parts_t parts;
    uint8_t biased = (uint8_t)(bits >> 23);

    parts.mantissa = bits & 0x7FFFFFUL;
    parts.exponent = -149;
    if (biased != 0) {
        parts.mantissa |= 0x800000UL;
        parts.exponent = (int16_t)(biased - 150);
    }
    return parts;
}

/* Cleared whole first, so that an analyser sees every byte set at once. */
static void exact_set(exact_t *value, uint32_t low)
{
    uint8_t index;

    memset(value, 0, sizeof *value);
    for (index = 0; index < 4u; index++) {
        value->byte[index] = (uint8_t)low;
        low >>= 8;
    }
}

/* The bit length, 0..PID_EXACT_BITS: the top byte set, then its top bit, so each count is bounded. */
uint16_t pid_exact_bits(const exact_t *value)
{
    uint8_t index = PID_EXACT_BYTES;

    while (index > 0) {
        uint8_t byte = value->byte[--index];

        if (byte != 0) {
            uint8_t bits = 8;

            for (; bits > 1 && !(byte & 0x80u); bits--) {
                byte = (uint8_t)(byte << 1);
            }
            return (uint16_t)(8u * index + bits);
        }
    }
    return 0;
}

/* value·2^count, a byte at a time and then a bit at a time; the callers keep the result within
 * PID_EXACT_BITS. */
void pid_exact_shift_left(exact_t *value, uint16_t count)
{
    if (count > PID_EXACT_BITS) {
        count = PID_EXACT_BITS;
    }
    for (; count >= 8u; count = (uint16_t)(count - 8u)) {
        uint8_t index;

        for (index = PID_EXACT_BYTES - 1u; index > 0; index--) {
            value->byte[index] = value->byte[index - 1u];
        }
        value->byte[0] = 0;
    }
    for (; count > 0; count--) {
        uint8_t carry = 0;
        uint8_t index;

        for (index = 0; index < PID_EXACT_BYTES; index++) {
            uint8_t byte = value->byte[index];

            value->byte[index] = (uint8_t)((uint8_t)(byte << 1) | carry);
            carry = (uint8_t)(byte >> 7);
        }
    }
}

/* floor(value / 2^count), a byte at a time and then a bit at a time; returns 1 where bits set were
 * shifted out. */
uint8_t pid_exact_shift_right(exact_t *value, uint16_t count)
{
    uint8_t lost = 0;

    if (count > PID_EXACT_BITS) {
        count = PID_EXACT_BITS;
    }
    for (; count >= 8u; count = (uint16_t)(count - 8u)) {
        uint8_t index;

        if (value->byte[0] != 0) {
            lost = 1;
        }
        for (index = 0; index < PID_EXACT_BYTES - 1u; index++) {
            value->byte[index] = value->byte[index + 1u];
        }
        value->byte[PID_EXACT_BYTES - 1u] = 0;
    }
    for (; count > 0; count--) {
        uint8_t carry = 0;
        uint8_t index = PID_EXACT_BYTES;

        if (value->byte[0] & 1u) {
            lost = 1;
        }
        while (index > 0) {
            uint8_t byte = value->byte[--index];

            value->byte[index] = (uint8_t)((byte >> 1) | carry);
            carry = (uint8_t)(byte << 7);
        }
    }
    return lost;
}

/* sum += addend, or with subtract, sum −= addend where sum >= addend: the carry or borrow in 16 bits. */
void pid_exact_add(exact_t *sum, const exact_t *addend, uint8_t subtract)
{
    uint16_t carry = 0;
    uint8_t index;

    for (index = 0; index < PID_EXACT_BYTES; index++) {
        uint16_t result = subtract ? (uint16_t)((uint16_t)sum->byte[index] - addend->byte[index] - carry)
                                   : (uint16_t)((uint16_t)sum->byte[index] + addend->byte[index] + carry);

        sum->byte[index] = (uint8_t)result;
        carry = (uint16_t)((result >> 8) & 1u);
    }
}

/* The low 32 bits. */
static uint32_t exact_low(const exact_t *value)
{
    uint32_t low = 0;
    uint8_t index = 4;

    while (index > 0) {
        low = (low << 8) | value->byte[--index];
    }
    return low;
}

static int8_t exact_compare(const exact_t *first, const exact_t *second)
{
    uint8_t index = PID_EXACT_BYTES;

    while (index > 0) {
        index--;
        if (first->byte[index] != second->byte[index]) {
            return first->byte[index] > second->byte[index] ? 1 : -1;
        }
    }
    return 0;
}

/* value·factor, by shifts and adds (no 64-bit multiply to link); the callers keep it within the bits. */
void pid_exact_multiply(exact_t *value, uint32_t factor)
{
    exact_t product;

    exact_set(&product, 0);
    for (; factor != 0; factor >>= 1) {
        if (factor & 1u) {
            pid_exact_add(&product, value, 0);
        }
        pid_exact_shift_left(value, 1);
    }
    *value = product;
}

static void ratio_set(ratio_t *ratio, uint32_t num, uint32_t den, int16_t exponent)
{
    exact_set(&ratio->num, num);
    exact_set(&ratio->den, den);
    ratio->exponent = exponent;
}

/*
 * round_half_up(ratio·2^shift), or QUANTISE_SATURATED where that is 2^17 or more. Scaling and overflow:
 * the value lies in [2^(n − d − 1 + k), 2^(n − d + 1 + k)) for n and d the bit lengths and k = exponent
 * + shift, so the shifts that remain after the checks are within d + 18 and n + 2 bits, and the
 * quotient of (2·num + den) by 2·den below 2^19.
 */
GAINS_OUT_OF_LINE static uint32_t quantise(const ratio_t *ratio, int16_t shift)
{
    exact_t num = ratio->num;
    exact_t den = ratio->den;
    int16_t num_bits = (int16_t)pid_exact_bits(&num);
    int16_t den_bits = (int16_t)pid_exact_bits(&den);
    int16_t scale = (int16_t)(ratio->exponent + shift);
    int16_t magnitude = (int16_t)(num_bits - den_bits + scale);
    uint32_t quotient = 0;
    uint8_t step;

    if (num_bits == 0 || magnitude <= -2) {
        return 0;
    }
    if (magnitude >= 18) {
        return QUANTISE_SATURATED;
    }
    if (scale >= 0) {
        pid_exact_shift_left(&num, (uint16_t)scale);
    } else {
        pid_exact_shift_left(&den, (uint16_t)-scale);
    }
    pid_exact_shift_left(&num, 1);
    pid_exact_add(&num, &den, 0);
    pid_exact_shift_left(&den, 19);
    for (step = 0; step < 19; step++) {
        quotient <<= 1;
        if (exact_compare(&num, &den) >= 0) {
            pid_exact_add(&num, &den, 1);
            quotient |= 1u;
        }
        pid_exact_shift_right(&den, 1);
    }
    return quotient < QUANTISE_SATURATED ? quotient : QUANTISE_SATURATED;
}

/* The largest e with round_half_up(ratio·2^e) <= PID_FACTOR_MAX (ratio > 0): the value lies in
 * [2^(x − 1), 2^(x + 1)) for x = bits(num) − bits(den) + exponent, so from e = 16 − x on it is at least
 * 2^15, and the answer is at most 15 − x, where the search starts; at 13 − x it is below 2^14. */
static int16_t finest_exponent(const ratio_t *ratio)
{
    int16_t exponent = (int16_t)(15 - ((int16_t)pid_exact_bits(&ratio->num) - (int16_t)pid_exact_bits(&ratio->den)) -
                                 ratio->exponent);
    uint8_t tries;

    for (tries = 0; tries < 4 && quantise(ratio, exponent) > PID_FACTOR_MAX; tries++) {
        exponent--;
    }
    return exponent;
}

/* |value − ratio·2^shift| > ratio·2^shift / 100: more than 1 % off. Both sides are multiplied by den
 * (and by 2^−shift where the scale is negative), so it compares integers. */
GAINS_OUT_OF_LINE static uint8_t coarse(const ratio_t *ratio, int16_t shift, uint32_t value)
{
    exact_t quantised = ratio->den;
    exact_t exact = ratio->num;
    exact_t difference;
    int16_t scale = (int16_t)(ratio->exponent + shift);

    pid_exact_multiply(&quantised, value);
    if (scale >= 0) {
        pid_exact_shift_left(&exact, (uint16_t)scale);
    } else {
        pid_exact_shift_left(&quantised, (uint16_t)-scale);
    }
    if (exact_compare(&quantised, &exact) >= 0) {
        difference = quantised;
        pid_exact_add(&difference, &exact, 1);
    } else {
        difference = exact;
        pid_exact_add(&difference, &quantised, 1);
    }
    pid_exact_multiply(&difference, 100);
    return (uint8_t)(exact_compare(&difference, &exact) > 0);
}

/* What a float of pid_gains_t is: ±0, a number > 0, or no number the function takes. */
#define KIND_ZERO 0
#define KIND_POSITIVE 1
#define KIND_INVALID 2

/* The floats of pid_gains_t, in its order. */
enum { FIELD_KP, FIELD_TI, FIELD_TD, FIELD_PERIOD, FIELD_B, FIELD_C, FIELD_N, FIELD_TT, FLOATS };

/* What the stages carry: the small fields first, within AVR's one-instruction reach of the pointer. */
typedef struct {
    uint32_t bits[FLOATS]; /* classify()'s, by the enum above */
    uint8_t kind[FLOATS];  /* KIND_*: what each is, in a byte that is quick to test */
    uint32_t tracking_bits;
    int32_t low;
    int32_t high;
    int32_t span;
    pid_scaling_t scaling;
    int16_t factor[3];
    uint8_t present[3];
    ratio_t gain[3];
    ratio_t scratch;
} gains_work_t;

/*
 * base + share·multiplier, floored (or with ceiling, raised) to an integer, where share is
 * magnitude·2^exponent >= 0. Beyond ±LIMIT_SATURATED it stops: such limits are refused or clamped by
 * max_i_term either way. Scaling and overflow: the magnitude has at most 174 bits and |multiplier| at
 * most 16, within PID_EXACT_BITS.
 */
GAINS_OUT_OF_LINE static int32_t add_share(int32_t base, const exact_t *magnitude, int16_t exponent,
                                           int32_t multiplier, uint8_t ceiling)
{
    exact_t product = *magnitude;
    uint8_t lost = 0;
    uint32_t low;
    int32_t whole;

    pid_exact_multiply(&product, (uint32_t)(multiplier < 0 ? -multiplier : multiplier));
    if (exponent >= 0) {
        if (pid_exact_bits(&product) != 0 && pid_exact_bits(&product) + (uint16_t)exponent > 30u) {
            exact_set(&product, LIMIT_SATURATED);
        }
        pid_exact_shift_left(&product, (uint16_t)exponent);
    } else {
        lost = pid_exact_shift_right(&product, (uint16_t)-exponent);
    }
    if (pid_exact_bits(&product) > 30u) {
        exact_set(&product, LIMIT_SATURATED);
    }
    low = exact_low(&product);
    /* At most LIMIT_SATURATED, by the checks above; the comparison shows it to an analyser too. */
    whole = low < LIMIT_SATURATED ? (int32_t)low : LIMIT_SATURATED;
    if (multiplier >= 0) {
        return base + whole + (ceiling ? lost : 0);
    }
    return base - whole - (ceiling ? 0 : lost);
}

/* The integral's limits in output counts (see integral_limits() of the specification). */
GAINS_OUT_OF_LINE static pid_status_t integral_limits(gains_work_t *work, const pid_gains_t *gains,
                                                      uint16_t features)
{
    int32_t input_low = INT16_MIN;
    int32_t input_high = INT16_MAX;
    exact_t *share = &work->scratch.num;
    exact_t *weight = &work->scratch.den;

    work->low = gains->output_min;
    work->high = gains->output_max;
    if (gains->input_min != 0 || gains->input_max != 0) {
        input_low = gains->input_min;
        input_high = gains->input_max;
    }
    if (work->kind[FIELD_KP] != KIND_ZERO && work->bits[FIELD_B] != FLOAT_ONE_BITS) {
        /* Kp·(1 − b), with 1 − b = (2^−e − m)·2^e for b = m·2^e (b <= 1, so e <= 0). */
        float_parts_t kp = parts_of(work->bits[FIELD_KP]);
        float_parts_t b = parts_of(work->bits[FIELD_B]);
        int16_t exponent = kp.exponent;

        exact_set(share, 1);
        if (work->kind[FIELD_B] != KIND_ZERO) {
            exact_set(weight, b.mantissa);
            pid_exact_shift_left(share, (uint16_t)-b.exponent);
            pid_exact_add(share, weight, 1);
            exponent = (int16_t)(exponent + b.exponent);
        }
        pid_exact_multiply(share, kp.mantissa);
        if (features & PID_GAINS_REVERSE) {
            work->low = add_share(work->low, share, exponent, -input_high, 0);
            work->high = add_share(work->high, share, exponent, -input_low, 1);
        } else {
            work->low = add_share(work->low, share, exponent, input_low, 0);
            work->high = add_share(work->high, share, exponent, input_high, 1);
        }
    }
    if (gains->max_i_term > 0) {
        work->low = work->low > -gains->max_i_term ? work->low : -gains->max_i_term;
        work->high = work->high < gains->max_i_term ? work->high : gains->max_i_term;
        if (work->low > work->high) {
            return PID_ERROR_MAX_I_TERM;
        }
    }
    work->span = -work->low > work->high ? -work->low : work->high;
    if (work->span > PID_INTEGRAL_LIMIT) {
        return gains->max_i_term > 0 ? PID_ERROR_MAX_I_TERM : PID_ERROR_INPUT;
    }
    work->span = work->span > 1 ? work->span : 1;
    return PID_OK;
}

/* The P, I and D gains per sample, Kp, Kp·T/Ti and Kp·Td/T, as ratios of mantissas; which are present. */
static void per_sample_gains(gains_work_t *work)
{
    float_parts_t kp = parts_of(work->bits[FIELD_KP]);
    float_parts_t period = parts_of(work->bits[FIELD_PERIOD]);
    float_parts_t ti = parts_of(work->bits[FIELD_TI]);
    float_parts_t td = parts_of(work->bits[FIELD_TD]);

    ratio_set(&work->gain[0], kp.mantissa, 1, kp.exponent);
    ratio_set(&work->gain[1], kp.mantissa, ti.mantissa, (int16_t)(kp.exponent + period.exponent - ti.exponent));
    pid_exact_multiply(&work->gain[1].num, period.mantissa);
    ratio_set(&work->gain[2], kp.mantissa, period.mantissa, (int16_t)(kp.exponent + td.exponent - period.exponent));
    pid_exact_multiply(&work->gain[2].num, td.mantissa);
    work->present[0] = (uint8_t)(work->kind[FIELD_KP] != KIND_ZERO);
    work->present[1] = (uint8_t)(work->kind[FIELD_KP] != KIND_ZERO && work->kind[FIELD_TI] != KIND_ZERO);
    work->present[2] = (uint8_t)(work->kind[FIELD_KP] != KIND_ZERO && work->kind[FIELD_TD] != KIND_ZERO);
}

static const pid_status_t term_error[3] = {PID_ERROR_KP, PID_ERROR_TI, PID_ERROR_TD};

/* The finest factor of every term at the finest sum the integral's span and the factors allow. */
static pid_status_t choose_scaling(gains_work_t *work, uint8_t wide)
{
    int16_t exponent[3] = {0, 0, 0};
    int16_t sum_shift = PID_SUM_SHIFT_MAX;
    int16_t room = 0;
    int16_t limit[3] = {PID_TERM_SHIFT_MAX, 0, PID_TERM_SHIFT_MAX};
    uint8_t down[3] = {0, 0, 0};
    uint8_t term;

    while (room < PID_NARROW_INTEGRAL_SHIFT_MAX && work->span <= (PID_INTEGRAL_LIMIT >> (room + 1))) {
        room++;
    }
    sum_shift = room < sum_shift ? room : sum_shift;
    for (term = 0; term < 3; term++) {
        if (work->present[term]) {
            exponent[term] = finest_exponent(&work->gain[term]);
            sum_shift = exponent[term] < sum_shift ? exponent[term] : sum_shift;
        }
    }
    for (term = 0; term < 3; term++) {
        if (work->present[term] && exponent[term] < 0) {
            return term_error[term];
        }
    }
    limit[1] = (int16_t)(wide ? PID_INTEGRAL_SHIFT_DOWN_MAX : room - sum_shift);
    for (term = 0; term < 3; term++) {
        if (work->present[term]) {
            int16_t finest = (int16_t)(exponent[term] - sum_shift);

            down[term] = (uint8_t)(finest < limit[term] ? finest : limit[term]);
        }
    }
    work->scaling.sum_shift = (uint8_t)sum_shift;
    work->scaling.p_shift_down = down[0];
    work->scaling.integral_shift_down = down[1];
    work->scaling.d_shift_down = down[2];
    return PID_OK;
}

/* round_half_up(65536·ratio), at most PID_UNIT_FRACTION_MAX. */
GAINS_OPTIONAL static uint16_t unit_fraction(const ratio_t *ratio)
{
    uint32_t factor = quantise(ratio, 16);

    return (uint16_t)(factor < PID_UNIT_FRACTION_MAX ? factor : PID_UNIT_FRACTION_MAX);
}

/* round_half_up(65536·T·N/(T·N + Td)), at most PID_UNIT_FRACTION_MAX. Where Td/(T·N) is below 2^−19 the
 * factor rounds to 65536 and where (T·N)/Td is below 2^−20 to 0, so the alignment of the two stays
 * within 44 bits. */
GAINS_OPTIONAL static uint16_t filter_factor(gains_work_t *work)
{
    ratio_t *step = &work->scratch;
    float_parts_t period = parts_of(work->bits[FIELD_PERIOD]);
    float_parts_t ratio = parts_of(work->bits[FIELD_N]);
    float_parts_t td = parts_of(work->bits[FIELD_TD]);
    int16_t offset = (int16_t)(td.exponent - period.exponent - ratio.exponent);
    int16_t time_bits;
    int16_t td_bits;

    ratio_set(step, period.mantissa, td.mantissa, 0);
    pid_exact_multiply(&step->num, ratio.mantissa);
    time_bits = (int16_t)pid_exact_bits(&step->num);
    td_bits = (int16_t)pid_exact_bits(&step->den);
    if (work->kind[FIELD_TD] == KIND_ZERO || td_bits - time_bits + 1 + offset <= -19) {
        return PID_UNIT_FRACTION_MAX;
    }
    if (td_bits + offset >= time_bits + 21) {
        return 0;
    }
    if (offset >= 0) {
        pid_exact_shift_left(&step->den, (uint16_t)offset);
    } else {
        pid_exact_shift_left(&step->num, (uint16_t)-offset);
    }
    pid_exact_add(&step->den, &step->num, 0);
    return unit_fraction(step);
}

/* round_half_up(65536·min(1, T/Tt)), at most PID_UNIT_FRACTION_MAX. */
GAINS_OPTIONAL static uint16_t tracking_factor(gains_work_t *work)
{
    float_parts_t period = parts_of(work->bits[FIELD_PERIOD]);
    float_parts_t tracking = parts_of(work->tracking_bits);

    if (work->bits[FIELD_PERIOD] >= work->tracking_bits) {
        return PID_UNIT_FRACTION_MAX;
    }
    ratio_set(&work->scratch, period.mantissa, tracking.mantissa, (int16_t)(period.exponent - tracking.exponent));
    return unit_fraction(&work->scratch);
}

/* round_half_up(weight·factor), for a weight 0..1. */
GAINS_OPTIONAL static int16_t weighted(gains_work_t *work, uint32_t weight_bits, int16_t factor)
{
    float_parts_t weight = parts_of(weight_bits);

    if (weight_bits == 0) {
        return 0;
    }
    ratio_set(&work->scratch, weight.mantissa, 1, weight.exponent);
    pid_exact_multiply(&work->scratch.num, (uint32_t)factor);
    return (int16_t)quantise(&work->scratch, 0);
}

/* Whether a weight is beyond what the feature set takes: outside 0..1, or, where it is not a fraction,
 * other than the value compiled in. */
static uint8_t weight_refused(uint32_t bits, uint16_t fraction, uint32_t compiled_bits)
{
    return (uint8_t)(bits > FLOAT_ONE_BITS || (!fraction && bits != compiled_bits));
}

/* The checks of every field that do not depend on the scaling, in the specification's order. */
static pid_status_t check_fields(gains_work_t *work, const pid_gains_t *gains, uint16_t features)
{
    const uint32_t *bits = work->bits;
    const uint8_t *kind = work->kind;
    uint8_t index;

    for (index = FIELD_KP; index <= FIELD_TD; index++) {
        if (kind[index] == KIND_INVALID) {
            return index == FIELD_KP ? PID_ERROR_KP : index == FIELD_TI ? PID_ERROR_TI : PID_ERROR_TD;
        }
    }
    if (kind[FIELD_KP] != KIND_ZERO && kind[FIELD_TI] != KIND_ZERO && !(features & PID_GAINS_INTEGRAL)) {
        return PID_ERROR_TI;
    }
    if (kind[FIELD_KP] != KIND_ZERO && kind[FIELD_TD] != KIND_ZERO && !(features & PID_GAINS_DERIVATIVE)) {
        return PID_ERROR_TD;
    }
    if (gains->output_min >= gains->output_max) {
        return PID_ERROR_OUTPUT;
    }
    if (weight_refused(bits[FIELD_B], features & PID_GAINS_B_FRACTION, features & PID_GAINS_B_ZERO ? 0 : FLOAT_ONE_BITS)) {
        return PID_ERROR_B;
    }
    if (weight_refused(bits[FIELD_C], features & PID_GAINS_C_FRACTION, features & PID_GAINS_C_ONE ? FLOAT_ONE_BITS : 0)) {
        return PID_ERROR_C;
    }
    if ((features & PID_GAINS_FILTER) ? (kind[FIELD_N] == KIND_ZERO || kind[FIELD_N] == KIND_INVALID) : kind[FIELD_N] != KIND_ZERO) {
        return PID_ERROR_N;
    }
    work->tracking_bits = bits[FIELD_TT];
    if (features & PID_GAINS_TRACKING) {
        if (kind[FIELD_TT] == KIND_ZERO) {
            if (kind[FIELD_TD] != KIND_ZERO || kind[FIELD_TI] == KIND_ZERO) {
                return PID_ERROR_TT;
            }
            work->tracking_bits = bits[FIELD_TI];
        }
        if (kind[FIELD_TT] == KIND_INVALID || work->tracking_bits < bits[FIELD_PERIOD]) {
            return PID_ERROR_TT;
        }
    } else if (kind[FIELD_TT] != KIND_ZERO) {
        return PID_ERROR_TT;
    }
    if (gains->max_i_term < 0) {
        return PID_ERROR_MAX_I_TERM;
    }
    if ((gains->input_min != 0 || gains->input_max != 0) && gains->input_min >= gains->input_max) {
        return PID_ERROR_INPUT;
    }
    return PID_OK;
}

/*
 * value·2^shift, for |value|·2^shift <= PID_INTEGRAL_LIMIT, which compute() has checked: doubled a bit at
 * a time within ±PID_INTEGRAL_LIMIT, which changes nothing, but shows the bound to an analyser.
 */
static int32_t scaled_limit(int32_t value, uint8_t shift)
{
    for (; shift > 0; shift--) {
        value = value > PID_INTEGRAL_LIMIT / 2 ? PID_INTEGRAL_LIMIT / 2
              : value < -PID_INTEGRAL_LIMIT / 2 ? -PID_INTEGRAL_LIMIT / 2 : value;
        value *= 2;
    }
    return value;
}

/* Every stage but the last: the checks, the limits, the scaling and the P, I and D factors. */
GAINS_OUT_OF_LINE static pid_status_t compute(gains_work_t *work, const pid_gains_t *gains, uint16_t features)
{
    pid_status_t status;
    uint8_t shift;
    uint8_t term;

    /* pid_gains_t starts with its eight floats, so their bits are its first bytes. */
    memcpy(work->bits, gains, sizeof work->bits);
    for (term = 0; term < FLOATS; term++) {
        work->bits[term] = classify(work->bits[term]);
        work->kind[term] = work->bits[term] == 0                     ? KIND_ZERO
                           : work->bits[term] == FLOAT_INFINITY_BITS ? KIND_INVALID
                                                                     : KIND_POSITIVE;
    }
    if (work->kind[FIELD_PERIOD] == KIND_INVALID || work->bits[FIELD_PERIOD] < SAMPLE_PERIOD_MIN_BITS) {
        return PID_ERROR_SAMPLE_PERIOD;
    }
    status = check_fields(work, gains, features);
    if (status == PID_OK) {
        status = integral_limits(work, gains, features);
    }
    if (status != PID_OK) {
        return status;
    }
    per_sample_gains(work);
    if (!(features & PID_GAINS_FIXED_SCALING)) {
        /* A firmware with no layout of run-time scaling compiles out the choice, which its layouts never
         * ask for. */
        if (!PID_HAS_RUN_TIME_SCALING) {
            return PID_ERROR_SCALING;
        }
        status = choose_scaling(work, (uint8_t)(features & PID_GAINS_WIDE ? 1 : 0));
        if (status != PID_OK) {
            return status;
        }
    }
    for (term = 0; term < 3; term++) {
        uint8_t down = term == 0 ? work->scaling.p_shift_down
                     : term == 1 ? work->scaling.integral_shift_down : work->scaling.d_shift_down;
        int16_t at = (int16_t)(work->scaling.sum_shift + down);
        uint32_t value = 0;

        if (work->present[term]) {
            value = quantise(&work->gain[term], at);
            /* From 51 on, rounding is within 1 %: 0.5 of at least 50.5. */
            if (value > PID_FACTOR_MAX || value == 0 ||
                (!gains->allow_coarse && value <= 50 && coarse(&work->gain[term], at, value))) {
                return term_error[term];
            }
        }
        work->factor[term] = (int16_t)value;
    }
    shift = (uint8_t)(work->scaling.sum_shift + ((features & PID_GAINS_WIDE) ? 0 : work->scaling.integral_shift_down));
    if (shift > PID_NARROW_INTEGRAL_SHIFT_MAX || work->span > (PID_INTEGRAL_LIMIT >> shift)) {
        return gains->max_i_term > 0 ? PID_ERROR_MAX_I_TERM : PID_ERROR_INPUT;
    }
    work->low = scaled_limit(work->low, shift);
    work->high = scaled_limit(work->high, shift);
    return PID_OK;
}

/*
 * The one implementation behind every layout's pid_params_from_gains(): its features (PID_GAINS_*), and its
 * scaling where the features have PID_GAINS_FIXED_SCALING.
 */
static pid_status_t params_from_gains_any_layout(pid_params_t *params, const pid_gains_t *gains, uint16_t features,
                                                 pid_scaling_t scaling)
{
    gains_work_t work;
    pid_status_t status;

    /* Every field defined from the start, whichever stage refuses: an analyser then needs no relation
     * between a status and what the stages before it set. */
    memset(&work, 0, sizeof work);
    work.scaling = scaling;
    status = compute(&work, gains, features);
    if (status != PID_OK) {
        return status;
    }
    params->p_factor = work.factor[0];
    params->i_factor = work.factor[1];
    params->d_factor = work.factor[2];
    params->output_min = gains->output_min;
    params->output_max = gains->output_max;
    params->integral_min = work.low;
    params->integral_max = work.high;
#if PID_HAS_P_SETPOINT_FACTOR
    params->p_setpoint_factor = (features & PID_GAINS_B_FRACTION) ? weighted(&work, work.bits[FIELD_B], work.factor[0]) : 0;
#endif
#if PID_HAS_D_SETPOINT_FACTOR
    params->d_setpoint_factor = (features & PID_GAINS_C_FRACTION) ? weighted(&work, work.bits[FIELD_C], work.factor[2]) : 0;
#endif
#if PID_HAS_FILTER
    params->filter_factor = (features & PID_GAINS_FILTER) ? filter_factor(&work) : 0;
#endif
#if PID_HAS_TRACKING
    params->tracking_factor = (features & PID_GAINS_TRACKING) ? tracking_factor(&work) : 0;
#endif
    params->scaling = work.scaling;
    return PID_OK;
}

/* Layout k's pid_params_from_gains(): its features, and its shifts where they are compiled in. */
#define PID_GAIN_FEATURES_OF(k)                                                                          \
    ((PID_L##k##_INTEGRAL_ACTION ? PID_GAINS_INTEGRAL : 0u) |                                            \
     (PID_L##k##_DERIVATIVE_ACTION ? PID_GAINS_DERIVATIVE : 0u) |                                        \
     (PID_L##k##_WIDE_INTEGRAL ? PID_GAINS_WIDE : 0u) | (PID_L##k##_REVERSE_ACTING ? PID_GAINS_REVERSE : 0u) | \
     (PID_L##k##_SETPOINT_WEIGHT_P == PID_WEIGHT_FRACTION ? PID_GAINS_B_FRACTION : 0u) |                  \
     (PID_L##k##_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO ? PID_GAINS_B_ZERO : 0u) |                          \
     (PID_L##k##_SETPOINT_WEIGHT_D == PID_WEIGHT_FRACTION ? PID_GAINS_C_FRACTION : 0u) |                  \
     (PID_L##k##_SETPOINT_WEIGHT_D == PID_WEIGHT_ONE ? PID_GAINS_C_ONE : 0u) |                            \
     (PID_L##k##_DERIVATIVE_FILTER ? PID_GAINS_FILTER : 0u) |                                             \
     (PID_L##k##_ANTI_WINDUP == PID_ANTI_WINDUP_BACK_CALCULATION ? PID_GAINS_TRACKING : 0u) |             \
     (PID_L##k##_FIXED_SCALING ? PID_GAINS_FIXED_SCALING : 0u))
#define PID_DEFINE_PARAMS_FROM_GAINS(k)                                                                  \
    pid_status_t pid_params_from_gains_l##k(pid_params_t *params, const pid_gains_t *gains)              \
    {                                                                                                    \
        pid_scaling_t scaling = {PID_L##k##_SUM_SHIFT, PID_L##k##_P_SHIFT_DOWN, PID_L##k##_D_SHIFT_DOWN,  \
                                 PID_L##k##_INTEGRAL_SHIFT_DOWN};                                         \
                                                                                                         \
        return params_from_gains_any_layout(params, gains, (uint16_t)PID_GAIN_FEATURES_OF(k), scaling);     \
    }

PID_DEFINE_PARAMS_FROM_GAINS(0)
#if PID_LAYOUT_COUNT > 1
PID_DEFINE_PARAMS_FROM_GAINS(1)
#endif
#if PID_LAYOUT_COUNT > 2
PID_DEFINE_PARAMS_FROM_GAINS(2)
#endif
#if PID_LAYOUT_COUNT > 3
PID_DEFINE_PARAMS_FROM_GAINS(3)
#endif
