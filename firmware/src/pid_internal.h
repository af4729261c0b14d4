/**
 * @file pid_internal.h
 * @brief Private to the implementation (pid.c and pid_step_avr.S): the layout being compiled and the
 *        helpers every layout shares.
 *
 * The implementation units compile their bodies once per layout of pid_config.h. Before each pass
 * they define PID_LAYOUT_INDEX; the macros below then stand for that layout: PID_SUM_SHIFT for
 * PID_L<k>_SUM_SHIFT, pid_step for pid_step_l<k>, and so on, so each body reads as if there were one
 * layout. They expand lazily, so they are defined once, here.
 */
#ifndef AVRPID_PID_INTERNAL_H
#define AVRPID_PID_INTERNAL_H

#include "pid.h"

#define PID_PASTE2(a, b) a##b
#define PID_PASTE3(a, b, c) a##b##c
#define PID_EXPANDED_PASTE2(a, b) PID_PASTE2(a, b)
#define PID_EXPANDED_PASTE3(a, b, c) PID_PASTE3(a, b, c)
/** PID_L<k>_<name> of the layout being compiled. */
#define PID_LAYOUT_VALUE(name) PID_EXPANDED_PASTE3(PID_L, PID_LAYOUT_INDEX, _##name)
/** <name>_l<k>: a function or object of the layout being compiled. */
#define PID_LAYOUT_NAME(name) PID_EXPANDED_PASTE2(name##_l, PID_LAYOUT_INDEX)

#define PID_SUM_SHIFT PID_LAYOUT_VALUE(SUM_SHIFT)
#define PID_P_SHIFT_DOWN PID_LAYOUT_VALUE(P_SHIFT_DOWN)
#define PID_D_SHIFT_DOWN PID_LAYOUT_VALUE(D_SHIFT_DOWN)
#define PID_INTEGRAL_SHIFT_DOWN PID_LAYOUT_VALUE(INTEGRAL_SHIFT_DOWN)
#define PID_WIDE_INTEGRAL PID_LAYOUT_VALUE(WIDE_INTEGRAL)
#define PID_INTEGRAL_ACTION PID_LAYOUT_VALUE(INTEGRAL_ACTION)
#define PID_DERIVATIVE_ACTION PID_LAYOUT_VALUE(DERIVATIVE_ACTION)
#define PID_REVERSE_ACTING PID_LAYOUT_VALUE(REVERSE_ACTING)
#define PID_SETPOINT_WEIGHT_P PID_LAYOUT_VALUE(SETPOINT_WEIGHT_P)
#define PID_SETPOINT_WEIGHT_D PID_LAYOUT_VALUE(SETPOINT_WEIGHT_D)
#define PID_DERIVATIVE_FILTER PID_LAYOUT_VALUE(DERIVATIVE_FILTER)
#define PID_ANTI_WINDUP PID_LAYOUT_VALUE(ANTI_WINDUP)
#define PID_FIXED_SCALING PID_LAYOUT_VALUE(FIXED_SCALING)

/*
 * The shifts in force for the layout being compiled, given the state's parameters: the layout's own
 * where its scaling is fixed, constants that fold as if there were nothing else, and otherwise the
 * controller's, which pid_init() has normalised into their ranges.
 */
#define PID_SUM_SHIFT_IN(params) ((uint8_t)(PID_FIXED_SCALING ? PID_SUM_SHIFT : (params)->scaling.sum_shift))
#define PID_P_SHIFT_IN(params) ((uint8_t)(PID_FIXED_SCALING ? PID_P_SHIFT_DOWN : (params)->scaling.p_shift_down))
#define PID_D_SHIFT_IN(params) ((uint8_t)(PID_FIXED_SCALING ? PID_D_SHIFT_DOWN : (params)->scaling.d_shift_down))
#define PID_INTEGRAL_SHIFT_IN(params) \
    ((uint8_t)(PID_FIXED_SCALING ? PID_INTEGRAL_SHIFT_DOWN : (params)->scaling.integral_shift_down))
/* The rounding half of the sum: 2^(F − 1), or 0 where F is 0. */
#define PID_HALF_STEP_IN(params) (((int32_t)1 << PID_SUM_SHIFT_IN(params)) >> 1)

/*
 * 1 when the layout has the features the kernel implements: setpoint weight b of 0 or 1, c = 0, no
 * derivative filter and clamping anti-windup.
 */
#define PID_KERNEL_FEATURES_OF(k)                                                                        \
    (PID_L##k##_SETPOINT_WEIGHT_P != PID_WEIGHT_FRACTION && PID_L##k##_SETPOINT_WEIGHT_D == PID_WEIGHT_ZERO && \
     !PID_L##k##_DERIVATIVE_FILTER && PID_L##k##_ANTI_WINDUP == PID_ANTI_WINDUP_CLAMP)
#define PID_EXPANDED_KERNEL_FEATURES_OF(k) PID_KERNEL_FEATURES_OF(k)
#define PID_KERNEL_FEATURES PID_EXPANDED_KERNEL_FEATURES_OF(PID_LAYOUT_INDEX)
/* 1 when the int32 arithmetic covers the layout: the kernel's features and a 32-bit integral. Every
 * other layout's C is the int64 one. */
#define PID_KERNEL_LAYOUT (PID_KERNEL_FEATURES && !PID_WIDE_INTEGRAL)
#define PID_BYTE_SHIFT(bits) ((bits) == 0 || (bits) == 8 || (bits) == 16)
/*
 * A 64-bit integral shifted down by 8 or 16 bits: within 2^29·2^16 plus an increment below 2^31, so 48
 * bits hold it, and its share of the sum is four whole bytes of it.
 */
#define PID_WIDE_KERNEL_SHIFT(bits) ((bits) == 8 || (bits) == 16)
#define PID_KERNEL_HANDLES_INTEGRAL                                                                 \
    (PID_WIDE_INTEGRAL ? (PID_INTEGRAL_ACTION && PID_WIDE_KERNEL_SHIFT(PID_INTEGRAL_SHIFT_DOWN)) \
                       : PID_BYTE_SHIFT(PID_INTEGRAL_SHIFT_DOWN))
/*
 * 1 when pid_step_avr.S implements the layout: a fixed scaling, the kernel's features, terms shifted by
 * whole bytes, and an integral of 32 bits, or of 48 within the 64-bit field, shifted by whole bytes. AVR cores
 * then run the assembly kernel (unless PID_PORTABLE_C is defined): with MUL its products are hardware
 * multiplies, without it (ATtiny85) shift-and-add. The other layouts run their C, as do the reduced
 * AVRtiny cores and the old ones without MOVW, whose register set and instructions the kernel does
 * not fit.
 */
#if defined(__AVR_HAVE_MOVW__) && !defined(__AVR_TINY__) && !defined(PID_PORTABLE_C)
#define PID_ASSEMBLY_CORE 1
#else
#define PID_ASSEMBLY_CORE 0
#endif
#define PID_ASSEMBLY_STEP                                                                          \
    (PID_ASSEMBLY_CORE && PID_FIXED_SCALING && PID_KERNEL_FEATURES && PID_BYTE_SHIFT(PID_P_SHIFT_DOWN) && \
     PID_BYTE_SHIFT(PID_D_SHIFT_DOWN) && PID_KERNEL_HANDLES_INTEGRAL)

/* The functions of the layout being compiled (pid_config.h may name the one layout's plainly). */
#undef pid_init
#undef pid_step
#undef pid_set_params
#undef pid_set_manual
#define pid_init PID_LAYOUT_NAME(pid_init)
#define pid_step PID_LAYOUT_NAME(pid_step)
#define pid_set_params PID_LAYOUT_NAME(pid_set_params)
#define pid_set_manual PID_LAYOUT_NAME(pid_set_manual)
#define pid_step_special PID_LAYOUT_NAME(pid_step_special)
#define pid_automatic_step PID_LAYOUT_NAME(pid_automatic_step)

/* Offsets of pid_state_t, for the assembly kernel; pid.c checks them against offsetof. */
#define PID_OFFSET_P_FACTOR 0
#define PID_OFFSET_I_FACTOR 2
#define PID_OFFSET_D_FACTOR 4
#define PID_OFFSET_OUTPUT_MIN 6
#define PID_OFFSET_OUTPUT_MAX 8
#define PID_OFFSET_INTEGRAL_MIN 10
#define PID_OFFSET_INTEGRAL_MAX 14
#define PID_OFFSET_INTEGRAL (18 + PID_PARAMS_OPTIONAL_BYTES)
#define PID_OFFSET_LAST_MEASUREMENT (30 + PID_PARAMS_OPTIONAL_BYTES)
#define PID_OFFSET_FLAGS (32 + PID_PARAMS_OPTIONAL_BYTES)
/* The per-step fields of the features only other layouts may have: r(n−1) and the filter's state. */
#define PID_STATE_OPTIONAL_BYTES (2 * PID_HAS_LAST_SETPOINT + 6 * PID_HAS_FILTER)
#define PID_OFFSET_WIDE_INTEGRAL (33 + PID_PARAMS_OPTIONAL_BYTES + PID_STATE_OPTIONAL_BYTES)
/* With every optional field, special_step ends at byte 62: the last ldd displacement the kernel can use.
 * A field added before it must come with a kernel that reaches it otherwise; the assembler says so. */
#define PID_OFFSET_SPECIAL_STEP (PID_OFFSET_WIDE_INTEGRAL + 8 * PID_HAS_WIDE_INTEGRAL)

#ifndef __ASSEMBLER__

#include <stddef.h>

#if PID_ASSEMBLY_CORE
/* pid_step_avr.S addresses the state by the offsets above. */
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
PID_REQUIRE_OFFSET(pid_state_t, flags, PID_OFFSET_FLAGS);
PID_REQUIRE_OFFSET(pid_state_t, special_step, PID_OFFSET_SPECIAL_STEP);
#if PID_HAS_WIDE_INTEGRAL
PID_REQUIRE_OFFSET(pid_state_t, wide_integral, PID_OFFSET_WIDE_INTEGRAL);
#endif
#endif

/* What a layout tells the code that every layout shares, beside its shifts: PID_OPTIONS_OF(k). */
#define PID_OPTION_INTEGRAL_ACTION 0x01u
#define PID_OPTION_DERIVATIVE_ACTION 0x02u
#define PID_OPTION_WIDE_INTEGRAL 0x04u
#define PID_OPTION_REVERSE_ACTING 0x08u
#define PID_OPTION_P_ON_MEASUREMENT 0x10u
#define PID_OPTION_FIXED_SCALING 0x20u
#define PID_OPTIONS_OF(k)                                                                                  \
    ((PID_L##k##_FIXED_SCALING ? PID_OPTION_FIXED_SCALING : 0u) |                                         \
     (PID_L##k##_INTEGRAL_ACTION ? PID_OPTION_INTEGRAL_ACTION : 0u) |                                     \
     (PID_L##k##_DERIVATIVE_ACTION ? PID_OPTION_DERIVATIVE_ACTION : 0u) |                                 \
     (PID_L##k##_WIDE_INTEGRAL ? PID_OPTION_WIDE_INTEGRAL : 0u) |                                         \
     (PID_L##k##_REVERSE_ACTING ? PID_OPTION_REVERSE_ACTING : 0u) |                                       \
     (PID_L##k##_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO ? PID_OPTION_P_ON_MEASUREMENT : 0u))
#define PID_EXPANDED_OPTIONS_OF(k) PID_OPTIONS_OF(k)
/* The options of the layout being compiled. */
#define PID_LAYOUT_OPTIONS PID_EXPANDED_OPTIONS_OF(PID_LAYOUT_INDEX)
/* The options some layout of the firmware has, and those every layout has. */
#if PID_LAYOUT_COUNT == 1
#define PID_SOME_OPTIONS PID_OPTIONS_OF(0)
#define PID_EVERY_OPTION PID_OPTIONS_OF(0)
#elif PID_LAYOUT_COUNT == 2
#define PID_SOME_OPTIONS (PID_OPTIONS_OF(0) | PID_OPTIONS_OF(1))
#define PID_EVERY_OPTION (PID_OPTIONS_OF(0) & PID_OPTIONS_OF(1))
#elif PID_LAYOUT_COUNT == 3
#define PID_SOME_OPTIONS (PID_OPTIONS_OF(0) | PID_OPTIONS_OF(1) | PID_OPTIONS_OF(2))
#define PID_EVERY_OPTION (PID_OPTIONS_OF(0) & PID_OPTIONS_OF(1) & PID_OPTIONS_OF(2))
#else
#define PID_SOME_OPTIONS (PID_OPTIONS_OF(0) | PID_OPTIONS_OF(1) | PID_OPTIONS_OF(2) | PID_OPTIONS_OF(3))
#define PID_EVERY_OPTION (PID_OPTIONS_OF(0) & PID_OPTIONS_OF(1) & PID_OPTIONS_OF(2) & PID_OPTIONS_OF(3))
#endif

/* The same among the layouts with the kernel's features only, for the code that only they share. */
#define PID_KERNEL_OPTIONS_OF(k) (PID_KERNEL_FEATURES_OF(k) ? PID_OPTIONS_OF(k) : 0u)
#define PID_KERNEL_MASK_OF(k) (PID_KERNEL_FEATURES_OF(k) ? PID_OPTIONS_OF(k) : 0xFFu)
#if PID_LAYOUT_COUNT == 1
#define PID_KERNEL_SOME_OPTIONS PID_KERNEL_OPTIONS_OF(0)
#define PID_KERNEL_EVERY_OPTION PID_KERNEL_MASK_OF(0)
#elif PID_LAYOUT_COUNT == 2
#define PID_KERNEL_SOME_OPTIONS (PID_KERNEL_OPTIONS_OF(0) | PID_KERNEL_OPTIONS_OF(1))
#define PID_KERNEL_EVERY_OPTION (PID_KERNEL_MASK_OF(0) & PID_KERNEL_MASK_OF(1))
#elif PID_LAYOUT_COUNT == 3
#define PID_KERNEL_SOME_OPTIONS (PID_KERNEL_OPTIONS_OF(0) | PID_KERNEL_OPTIONS_OF(1) | PID_KERNEL_OPTIONS_OF(2))
#define PID_KERNEL_EVERY_OPTION (PID_KERNEL_MASK_OF(0) & PID_KERNEL_MASK_OF(1) & PID_KERNEL_MASK_OF(2))
#else
#define PID_KERNEL_SOME_OPTIONS \
    (PID_KERNEL_OPTIONS_OF(0) | PID_KERNEL_OPTIONS_OF(1) | PID_KERNEL_OPTIONS_OF(2) | PID_KERNEL_OPTIONS_OF(3))
#define PID_KERNEL_EVERY_OPTION \
    (PID_KERNEL_MASK_OF(0) & PID_KERNEL_MASK_OF(1) & PID_KERNEL_MASK_OF(2) & PID_KERNEL_MASK_OF(3))
#endif

/* Per layout: s·value, with s = −1 for reverse action. */
#define PID_DIRECTION(value) (PID_REVERSE_ACTING ? -(value) : (value))
/* 2^30: a P + D or an increment this large outweighs any integral (|integral| <= 2^29). */
#define PID_DECISIVE (PID_INTEGRAL_LIMIT * 2)

/*
 * Two implementation-defined behaviours are relied on, and they hold on every gcc and clang target:
 * >> of a negative value is an arithmetic shift, and an unsigned value beyond a signed type's range
 * converts modulo 2^N (scale_up and the kernel layouts' 16×16-bit products and output). Compile
 * failure here is better than a silently different result.
 */
typedef char pid_requires_arithmetic_shift[((int32_t)-256 >> 7) == -2 && ((int64_t)-256 >> 7) == -2 &&
                                           (int32_t)(uint32_t)0xFFFFFFFFu == -1 &&
                                           (int16_t)(uint16_t)0xFFFFu == -1 ? 1 : -1];

/*
 * The helpers below are inlined wherever they are used: otherwise gcc's choice would depend on how
 * many layouts call them, and a controller would run slower beside others than alone.
 */
#if defined(__GNUC__)
#define PID_INLINE __attribute__((always_inline)) static inline
#define PID_NOINLINE __attribute__((noinline))
#define PID_MAYBE_UNUSED __attribute__((unused))
#else
#define PID_INLINE static inline
#define PID_NOINLINE
#define PID_MAYBE_UNUSED
#endif
/* What every layout shares: with several, one copy, where gcc would inline it into each layout's entry
 * points; with one, gcc may inline it there and fold the layout's constants. */
#if defined(__GNUC__) && PID_LAYOUT_COUNT > 1
#define PID_SHARED __attribute__((noinline)) static
#else
#define PID_SHARED static
#endif

/*
 * A difference of two int16 values as the kernel holds it: its low 16 bits, wrapped, and its sign,
 * the 17th bit. avr-gcc multiplies a genuine 16-bit operand with four MULs (__umulhisi3), where the
 * low half of an int32 would take its 16×32 helper with six.
 */
typedef struct {
    uint16_t low;
    uint8_t negative;
} pid_difference_t;

PID_INLINE int32_t clamp_int32(int32_t value, int32_t low, int32_t high)
{
    if (value < low) {
        return low;
    }
    if (value > high) {
        return high;
    }
    return value;
}

PID_INLINE int64_t clamp_int64(int64_t value, int64_t low, int64_t high)
{
    if (value < low) {
        return low;
    }
    if (value > high) {
        return high;
    }
    return value;
}

/* value·2^shift for any sign (<< of a negative value would be undefined): gcc compiles the product by a
 * power of two as the shift, and an analyser bounds it as a product. */
PID_INLINE int64_t scale_up(int64_t value, int shift)
{
    return value * ((int64_t)1 << shift);
}

/*
 * Whether a layout's options include option: a constant where the layouts that share the code agree on
 * it (some: the options any of them has; every: those all of them have), so that code compiles only
 * what some layout needs.
 */
PID_INLINE uint8_t option_among(uint8_t options, uint8_t option, uint8_t some, uint8_t every)
{
    if (!(some & option)) {
        return 0;
    }
    if (every & option) {
        return 1;
    }
    return (uint8_t)((options & option) != 0);
}

/* Among every layout of the firmware. */
PID_INLINE uint8_t has_option(uint8_t options, uint8_t option)
{
    return option_among(options, option, (uint8_t)PID_SOME_OPTIONS, (uint8_t)PID_EVERY_OPTION);
}

/* Among the layouts with the kernel's features, for the mode-change step only they share. */
PID_INLINE uint8_t has_kernel_option(uint8_t options, uint8_t option)
{
    return option_among(options, option, (uint8_t)PID_KERNEL_SOME_OPTIONS, (uint8_t)PID_KERNEL_EVERY_OPTION);
}

PID_INLINE int16_t factor_in_range(int16_t factor)
{
    return (factor < 0) ? (int16_t)0 : factor;
}

/* A controller's scaling with each shift in its range (pid.h's pid_scaling_t), as the model normalises it. */
PID_INLINE void normalise_scaling(pid_scaling_t *scaling, uint8_t wide_integral)
{
    uint8_t integral_max;

    if (scaling->sum_shift > PID_SUM_SHIFT_MAX) {
        scaling->sum_shift = PID_SUM_SHIFT_MAX;
    }
    if (scaling->p_shift_down > PID_TERM_SHIFT_MAX) {
        scaling->p_shift_down = PID_TERM_SHIFT_MAX;
    }
    if (scaling->d_shift_down > PID_TERM_SHIFT_MAX) {
        scaling->d_shift_down = PID_TERM_SHIFT_MAX;
    }
    integral_max = wide_integral ? (uint8_t)PID_INTEGRAL_SHIFT_DOWN_MAX
                                 : (uint8_t)(PID_NARROW_INTEGRAL_SHIFT_MAX - scaling->sum_shift);
    if (scaling->integral_shift_down > integral_max) {
        scaling->integral_shift_down = integral_max;
    }
}

PID_INLINE int32_t clamp_integral(const pid_state_t *state, int32_t value)
{
    return clamp_int32(value, state->params.integral_min, state->params.integral_max);
}

/*
 * factor·value for factor 0..32767 and |value| <= 65535: below 2^31, so exact. The zero-extended
 * factor lets avr-gcc use its 16×32 helper (__muluhisi3) rather than a full 32×32 (or, worse,
 * 64×64) multiply.
 */
PID_INLINE int32_t multiply_factor(int16_t factor, int32_t value)
{
    return (int32_t)(uint16_t)factor * value;
}

/* Top byte of a two's complement int32: its sign and the seven bits below. */
PID_INLINE uint8_t top_byte(uint32_t value)
{
    return (uint8_t)(value >> 24);
}

/*
 * value within [−2^30, 2^30): a plain range check, and a macro, so that an analyser narrows the value
 * itself in each branch (through a function's result it could not).
 */
#define PID_WITHIN_2_30(value) ((value) >= -PID_DECISIVE && (value) < PID_DECISIVE)

/*
 * clamp(integral + increment, limits) for |integral| <= 2^29 and any int32 increment: one outside
 * ±2^30 takes the integral to the limit by its sign; inside, the sum stays below 2^31.
 */
PID_INLINE int32_t integrate(const pid_params_t *params, int32_t integral, int32_t increment)
{
    if (PID_WITHIN_2_30(increment)) {
        return clamp_int32(integral + increment, params->integral_min, params->integral_max);
    }
    return (increment < 0) ? params->integral_min : params->integral_max;
}

/*
 * clamp(integral + value·2^shift, limits) for a value in the sum's units and shift <= 29: a shifted value
 * of 2^30 or more outweighs any integral (|limits| <= 2^29 in those units), so it goes to the limit by
 * its sign, and 1 << (30 − shift) is defined; below that the product is below 2^30.
 */
PID_INLINE int32_t integrate_scaled(const pid_params_t *params, int32_t integral, int32_t value, uint8_t shift)
{
    const int32_t decisive = (int32_t)1 << (30 - shift);

    /* For an analyser: each shift apart, so that it sees |value·2^shift| < 2^30 below. */
    /*@ split shift; */
    if (value >= decisive) {
        return params->integral_max;
    }
    if (value <= -decisive) {
        return params->integral_min;
    }
    return integrate(params, integral, value * ((int32_t)1 << shift));
}

/*
 * floor(value·fraction / 2^16) for |value| <= 2^31 − 1 and fraction 0..65535, without a 64-bit
 * multiply: value = high·2^16 + low with low 0..65535, and the low part's share is non-negative,
 * so the floor splits. The result lies between 0 and value.
 */
PID_INLINE int32_t scale_by_fraction(int32_t value, uint16_t fraction)
{
    int16_t high = (int16_t)(value >> 16);
    uint16_t low = (uint16_t)((uint32_t)value & 0xFFFFu);

    return (int32_t)high * fraction + (int32_t)(((uint32_t)low * fraction) >> 16);
}

/*
 * The int32 terms of the layouts with the kernel's features, for their C step and their mode-change
 * step. Each takes the layout's shifts and options as arguments: the C step passes its constants, which
 * fold away; the mode-change step, shared by those layouts, passes them at run time.
 */

/* s·(minuend − subtrahend), with s = −1 for reverse action: the subtraction the other way round. */
PID_INLINE pid_difference_t directed_difference(int16_t minuend, int16_t subtrahend, uint8_t reverse)
{
    int16_t from = reverse ? subtrahend : minuend;
    int16_t to = reverse ? minuend : subtrahend;
    pid_difference_t difference;

    difference.low = (uint16_t)((uint16_t)from - (uint16_t)to);
    difference.negative = (uint8_t)(from < to);
    return difference;
}

/*
 * factor·difference for a factor 0..32767, exactly (below 2^31): a negative difference is its low
 * bits minus 2^16, so the product is the unsigned one minus factor·2^16, modulo 2^32.
 */
PID_INLINE int32_t multiply_difference(int16_t factor, pid_difference_t difference)
{
    uint32_t product = (uint32_t)(uint16_t)factor * difference.low;

    if (difference.negative) {
        product -= (uint32_t)(uint16_t)factor << 16;
    }
    return (int32_t)product;
}

/* clamp(a + b, ±2^30) for any int32 a and b, exactly: a wrapped sum that lost its sign is beyond it. */
PID_INLINE int32_t limited_sum(int32_t a, int32_t b)
{
    uint32_t sum = (uint32_t)a + (uint32_t)b;

    if ((top_byte((uint32_t)a) ^ top_byte(sum)) & (top_byte((uint32_t)b) ^ top_byte(sum)) & 0x80u) {
        return (a < 0) ? -PID_DECISIVE : PID_DECISIVE;
    }
    {
        /* No overflow, so the sum is representable and the conversion exact. */
        int32_t exact = (sum >= 0x80000000u) ? -(int32_t)(~sum) - 1 : (int32_t)sum;

        if (!PID_WITHIN_2_30(exact)) {
            return (exact < 0) ? -PID_DECISIVE : PID_DECISIVE;
        }
        return exact;
    }
}

/*
 * The P term for e = s·(r − y) with b = 1, or for −s·y with b = 0 (on_measurement), exactly: below
 * 2^31 in magnitude.
 */
PID_INLINE int32_t kernel_proportional(int16_t p_factor, pid_difference_t error, int16_t measurement,
                                       uint8_t shift_down, uint8_t on_measurement, uint8_t reverse)
{
    pid_difference_t input = on_measurement ? directed_difference(0, measurement, reverse) : error;

    return multiply_difference(p_factor, input) >> shift_down;
}

/* The D term from the history (0 on the first step), exactly: below 2^31. */
PID_INLINE int32_t kernel_derivative(const pid_state_t *state, int16_t measurement, uint8_t shift_down,
                                     uint8_t reverse, uint8_t derivative_action)
{
    /* On the first step y(n−1) is unknown; a zero difference avoids AVR221's derivative kick. */
    int16_t last = (state->flags & PID_FLAG_HAS_LAST) ? state->last_measurement : measurement;

    if (!derivative_action) {
        return 0;
    }
    return multiply_difference(state->params.d_factor, directed_difference(last, measurement, reverse)) >>
           shift_down;
}

/*
 * The mode-change step that pid_set_manual() or pid_set_params() stored in the state: called out of line,
 * so that the C steps' automatic path is compiled as it would be around a direct call.
 */
/* Unused where every layout runs the assembly kernel. */
PID_NOINLINE PID_MAYBE_UNUSED static int16_t hand_over(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    return state->special_step(state, setpoint, measurement);
}

/* Conditional integration: is e pushing an output that the last step clamped further into its limit? */
PID_INLINE uint8_t pushes_further(uint8_t flags, uint8_t error_negative)
{
    return (uint8_t)(flags & (error_negative ? PID_FLAG_BELOW_MIN : PID_FLAG_ABOVE_MAX));
}

/*
 * The optional fields of pid_params_t and pid_state_t, which exist where a layout of the firmware uses
 * them, are read and written here, under their conditions, so that the code every layout shares reads
 * plainly.
 */

#if PID_HAS_WIDE_INTEGRAL
PID_INLINE int64_t wide_integral_of(const pid_state_t *state)
{
    return state->wide_integral;
}

/* clamp(value, the wide integral's limits), stored as the wide integral; one copy, as its 64-bit
 * compares are long. */
PID_NOINLINE static void settle_wide_integral(pid_state_t *state, int64_t value)
{
    state->wide_integral = clamp_int64(value, state->wide_integral_min, state->wide_integral_max);
}

/* The wide integral's limits: integral_min and integral_max (in the sum's units) shifted into its own. */
PID_INLINE void scale_wide_limits(pid_state_t *state, uint8_t integral_shift_down)
{
    state->wide_integral_min = scale_up(state->params.integral_min, integral_shift_down);
    state->wide_integral_max = scale_up(state->params.integral_max, integral_shift_down);
}

PID_INLINE int64_t wide_integral_min_of(const pid_state_t *state)
{
    return state->wide_integral_min;
}

PID_INLINE int64_t wide_integral_max_of(const pid_state_t *state)
{
    return state->wide_integral_max;
}
#else
PID_INLINE int64_t wide_integral_of(const pid_state_t *state)
{
    (void)state;
    return 0;
}

PID_INLINE void settle_wide_integral(pid_state_t *state, int64_t value)
{
    (void)state;
    (void)value;
}

PID_INLINE void scale_wide_limits(pid_state_t *state, uint8_t integral_shift_down)
{
    (void)state;
    (void)integral_shift_down;
}

PID_INLINE int64_t wide_integral_min_of(const pid_state_t *state)
{
    (void)state;
    return 0;
}

PID_INLINE int64_t wide_integral_max_of(const pid_state_t *state)
{
    (void)state;
    return 0;
}
#endif

/* The setpoint weights' factors in 0..32767, as pid_init() keeps the gains'. */
PID_INLINE void normalise_setpoint_factors(pid_params_t *params)
{
#if PID_HAS_P_SETPOINT_FACTOR
    params->p_setpoint_factor = factor_in_range(params->p_setpoint_factor);
#endif
#if PID_HAS_D_SETPOINT_FACTOR
    params->d_setpoint_factor = factor_in_range(params->d_setpoint_factor);
#endif
    (void)params;
}

/* The setpoint weights' factors, and r(n−1): 0 where no layout of the firmware has them. */
PID_INLINE int16_t p_setpoint_factor_of(const pid_params_t *params)
{
#if PID_HAS_P_SETPOINT_FACTOR
    return params->p_setpoint_factor;
#else
    (void)params;
    return 0;
#endif
}

PID_INLINE int16_t d_setpoint_factor_of(const pid_params_t *params)
{
#if PID_HAS_D_SETPOINT_FACTOR
    return params->d_setpoint_factor;
#else
    (void)params;
    return 0;
#endif
}

PID_INLINE int16_t last_setpoint_of(const pid_state_t *state)
{
#if PID_HAS_LAST_SETPOINT
    return state->last_setpoint;
#else
    (void)state;
    return 0;
#endif
}

PID_INLINE void set_last_setpoint(pid_state_t *state, int16_t setpoint)
{
#if PID_HAS_LAST_SETPOINT
    state->last_setpoint = setpoint;
#endif
    (void)state;
    (void)setpoint;
}

/* The optional features' history forgotten: r(n−1) and the filter's state. */
PID_INLINE void clear_optional_history(pid_state_t *state)
{
#if PID_HAS_LAST_SETPOINT
    state->last_setpoint = 0;
#endif
#if PID_HAS_FILTER
    state->derivative = 0;
    state->derivative_fraction = 0;
#endif
    (void)state;
}

/*
 * clamp(value·2^shift, low, high), floored where shift < 0, for any value and |low|, |high| <= 2^61. Scaled
 * up a bit at a time, within the limits widened to include 0: a value past one of them stays past it as
 * it doubles, so the result is the same, and each doubling stays below 2^62 where an analyser sees it.
 * Out of line: only the step of a change of scaling, which is rare and not timed, uses it.
 */
PID_NOINLINE PID_MAYBE_UNUSED static int64_t rescale_within(int64_t value, int8_t shift, int64_t low, int64_t high)
{
    if (shift > 0) {
        int64_t lowest = (low < 0) ? low : 0;
        int64_t highest = (high > 0) ? high : 0;
        int8_t bit;

        value = clamp_int64(value, lowest, highest);
        for (bit = 0; bit < shift; bit++) {
            value = clamp_int64(value * 2, lowest, highest);
        }
    } else {
        value >>= -shift;
    }
    return clamp_int64(value, low, high);
}

/* The filter's state, derivative + derivative_fraction/2^16 of the sum, moved by shift bits of the sum
 * (|shift| <= 13, so below 2^59), floored and kept within ±(2^30 − 1) of the sum. */
PID_INLINE void move_filter_state(pid_state_t *state, int8_t shift)
{
#if PID_HAS_FILTER
    int64_t limit = scale_up(PID_DECISIVE - 1, 16);
    int64_t value = rescale_within(scale_up(state->derivative, 16) + state->derivative_fraction, shift, -limit, limit);

    state->derivative = (int32_t)(value >> 16);
    state->derivative_fraction = (uint16_t)((uint64_t)value & 0xFFFFu);
#endif
    (void)state;
    (void)shift;
}

/* The gains of the parameters into the state's retune_* fields, as pid_set_params() keeps them. */
PID_INLINE void save_gains(pid_state_t *state)
{
    state->retune_p_factor = state->params.p_factor;
    state->retune_i_factor = state->params.i_factor;
    state->retune_d_factor = state->params.d_factor;
#if PID_HAS_P_SETPOINT_FACTOR
    state->retune_p_setpoint_factor = state->params.p_setpoint_factor;
#endif
#if PID_HAS_D_SETPOINT_FACTOR
    state->retune_d_setpoint_factor = state->params.d_setpoint_factor;
#endif
#if PID_HAS_FILTER
    state->retune_filter_factor = state->params.filter_factor;
#endif
#if PID_HAS_TRACKING
    state->retune_tracking_factor = state->params.tracking_factor;
#endif
}

PID_INLINE uint8_t same_scaling(const pid_scaling_t *a, const pid_scaling_t *b)
{
    return (uint8_t)(a->sum_shift == b->sum_shift && a->p_shift_down == b->p_shift_down &&
                     a->d_shift_down == b->d_shift_down && a->integral_shift_down == b->integral_shift_down);
}

#define PID_SWAP(type, a, b) \
    do {                     \
        type swapped = (a);  \
        (a) = (b);           \
        (b) = swapped;       \
    } while (0)

/* Exchange the gains in force with those kept by pid_set_params(): the step of a change runs between two. */
PID_NOINLINE static void swap_gains(pid_state_t *state)
{
    PID_SWAP(int16_t, state->retune_p_factor, state->params.p_factor);
    PID_SWAP(int16_t, state->retune_i_factor, state->params.i_factor);
    PID_SWAP(int16_t, state->retune_d_factor, state->params.d_factor);
#if PID_HAS_P_SETPOINT_FACTOR
    PID_SWAP(int16_t, state->retune_p_setpoint_factor, state->params.p_setpoint_factor);
#endif
#if PID_HAS_D_SETPOINT_FACTOR
    PID_SWAP(int16_t, state->retune_d_setpoint_factor, state->params.d_setpoint_factor);
#endif
#if PID_HAS_FILTER
    PID_SWAP(uint16_t, state->retune_filter_factor, state->params.filter_factor);
#endif
#if PID_HAS_TRACKING
    PID_SWAP(uint16_t, state->retune_tracking_factor, state->params.tracking_factor);
#endif
}

#endif /* !__ASSEMBLER__ */

#endif /* AVRPID_PID_INTERNAL_H */
