/*
 * pid_step_avr.S: pid_step() for AVR cores, with or without a hardware multiplier.
 *
 * The same function as the int32 C in pid.c, to the bit: the simavr tests
 * compare both against avrpid.model. It exists for speed, and covers the
 * layouts pid.h calls PID_KERNEL_LAYOUT (b of 0 or 1, c = 0, no filter,
 * clamping anti-windup), with any scaling and either direction; the shifts
 * and the direction are assembled in from pid_config.h, so they cost
 * nothing at run time. What makes it several times cheaper than avr-gcc's
 * code for the C:
 * - a factor (0..32767) times a 17-bit difference is four MULs plus a sign
 *   fix, inline, where libgcc's __muluhisi3 costs a call and six MULs; on a
 *   core without MUL it is a 16-step shift and add (about 125 cycles) where
 *   libgcc's 32-step __mulsi3 costs up to twice that;
 * - after the 32-bit P + D addition the V and S flags are the signed overflow
 *   test and the true sign, so no sign-bit arithmetic is needed;
 * - the 8- and 16-bit shifts between the terms' scales are byte moves;
 * - the signs of e and Δy come from the subtraction's flags, and the limit
 *   that clamps the integral is compared in registers, so a clamp is two movw;
 * - only four call-saved registers are used (six with proportional on
 *   measurement).
 *
 * Define PID_PORTABLE_C to build the C path on these cores instead.
 *
 * Register use (avr-gcc ABI): r25:r24 state, r23:r22 setpoint,
 * r21:r20 measurement in; r25:r24 result out; r18-r27, r30, r31 and r0 are
 * free; r1 must be zero on return; r14-r17 are saved and restored.
 * Inside: Z = state, e in r26:r19:r18, Δy in r23:r25:r24, r22 = 0,
 * factors in r21:r20 once the measurement is used, products in r17..r14
 * and r27:r26:r19:r18, the integral's limit in the factor pair and r1:r0.
 */
#include "pid.h"

#if PID_ASSEMBLY_STEP

/* pid_state_t layout; pid.c asserts the same offsets with offsetof. */
#define P_FACTOR         0
#define I_FACTOR         2
#define D_FACTOR         4
#define OUTPUT_MIN       6
#define OUTPUT_MAX       8
#define INTEGRAL_MIN     10
#define INTEGRAL_MAX     14
#define INTEGRAL         18
#define TOTAL_BELOW_MIN  22
#define TOTAL_ABOVE_MAX  26
#define LAST_MEASUREMENT 30
#define FLAGS            36

#define zero r22

#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO
/* Proportional on measurement keeps −y in r27:r21:r20 through the I stage, so factors go to r13:r12. */
#define FACTOR_LO r12
#define FACTOR_HI r13
#define SAVED_FACTOR_REGISTERS 1
#else
#define FACTOR_LO r20
#define FACTOR_HI r21
#define SAVED_FACTOR_REGISTERS 0
#endif

/*
 * p3:p2:p1:p0 = factor × x, exactly, for a factor fh:fl in 0..32767 and a
 * 17-bit signed x = xs:xh:xl whose top byte xs is 0x00 or 0xFF. The unsigned
 * 16×16 product of fh:fl and xh:xl is below 2^31; a negative x is
 * that product minus factor·2^16.
 */
#if defined(__AVR_HAVE_MUL__)
.macro UNSIGNED_PRODUCT fl, fh, xl, xh, p0, p1, p2, p3
    mul  \fl, \xl
    movw \p0, r0
    mul  \fh, \xh
    movw \p2, r0
    mul  \fl, \xh
    add  \p1, r0
    adc  \p2, r1
    adc  \p3, zero
    mul  \fh, \xl
    add  \p1, r0
    adc  \p2, r1
    adc  \p3, zero
.endm
#else
/*
 * Without MUL: shift and add, sixteen steps of at most 7 cycles in four
 * rounds of four. The factor's copy in p1:p0 is shifted out bit by bit at
 * the bottom while the product grows in from the top, so no register beyond
 * the product's is needed; r0 counts the rounds (dec leaves C alone).
 */
.macro UNSIGNED_PRODUCT fl, fh, xl, xh, p0, p1, p2, p3
    movw \p0, \fl
    ldi  \p3, 4
    mov  r0, \p3
    clr  \p3
    clr  \p2
    lsr  \p1
    ror  \p0
1:
    .rept 4
    brcc 2f
    add  \p2, \xl
    adc  \p3, \xh
2:  ror  \p3
    ror  \p2
    ror  \p1
    ror  \p0
    .endr
    dec  r0
    brne 1b
.endm
#endif

.macro MULTIPLY_FACTOR fl, fh, xl, xh, xs, p0, p1, p2, p3
    UNSIGNED_PRODUCT \fl, \fh, \xl, \xh, \p0, \p1, \p2, \p3
    sbrs \xs, 7
    rjmp 3f
    sub  \p2, \fl
    sbc  \p3, \fh
3:
.endm

/* x = −x for a 17-bit x = xs:xh:xl (xh and xs in r16..r31); ±65535 and 65536 stay within 17 bits. */
.macro NEGATE24 xl, xh, xs
    com  \xs
    com  \xh
    neg  \xl
    sbci \xh, 0xFF
    sbci \xs, 0xFF
.endm

/* p3:p2:p1:p0 = floor(p / 2^bits) for bits 0, 8 or 16: the byte moves of an arithmetic shift. */
.macro SHIFT_DOWN bits, p0, p1, p2, p3
    .if \bits == 8
    mov  \p0, \p1
    mov  \p1, \p2
    mov  \p2, \p3
    lsl  \p3
    sbc  \p3, \p3
    .elseif \bits == 16
    movw \p0, \p2
    lsl  \p3
    sbc  \p3, \p3
    mov  \p2, \p3
    .endif
.endm

/* Load the int32 at Z+offset into d3:d2:d1:d0. */
.macro LOAD32 offset, d0, d1, d2, d3
    ldd  \d0, Z+\offset
    ldd  \d1, Z+\offset+1
    ldd  \d2, Z+\offset+2
    ldd  \d3, Z+\offset+3
.endm

/*
 * Branch to label unless the int32 with top byte top is within [−2^30, 2^30), that is unless
 * bits 31 and 30 agree: lsl leaves V = N ⊕ C = bit 30 ⊕ bit 31. Clobbers r0.
 */
.macro BRANCH_UNLESS_WITHIN_2_30 top, label
    mov  r0, \top
    lsl  r0
    brvs \label
.endm

/*
 * first/rest applied byte by byte, low to high, to a3:a2:a1:a0 and the int32 at Z+offset:
 * add/adc adds it, cp/cpc compares with it (signed, from the flags). ldd leaves the flags alone.
 */
.macro WITH_INT32 first, rest, offset, a0, a1, a2, a3
    ldd  r0, Z+\offset
    \first  \a0, r0
    ldd  r0, Z+\offset+1
    \rest  \a1, r0
    ldd  r0, Z+\offset+2
    \rest  \a2, r0
    ldd  r0, Z+\offset+3
    \rest  \a3, r0
.endm

/* Signed compare of a3:a2:a1:a0 with b3:b2:b1:b0, for brlt/brge. */
.macro COMPARE_REGISTERS a0, a1, a2, a3, b0, b1, b2, b3
    cp   \a0, \b0
    cpc  \a1, \b1
    cpc  \a2, \b2
    cpc  \a3, \b3
.endm

.macro ADD32 offset, a0, a1, a2, a3
    WITH_INT32 add, adc, \offset, \a0, \a1, \a2, \a3
.endm

.macro COMPARE32 offset, a0, a1, a2, a3
    WITH_INT32 cp, cpc, \offset, \a0, \a1, \a2, \a3
.endm

/* a3:a2:a1:a0 += floor(integral / 2^PID_INTEGRAL_SHIFT_DOWN), read from the state; clobbers t and sign. */
.macro ADD_INTEGRAL a0, a1, a2, a3, t, sign
#if PID_INTEGRAL_SHIFT_DOWN == 0
    ADD32 INTEGRAL, \a0, \a1, \a2, \a3
#else
    /* The dropped bytes are replaced by copies of the sign, formed before the carry chain starts. */
    ldd  \t, Z+INTEGRAL+3
    clr  \sign
    sbrc \t, 7
    com  \sign
#if PID_INTEGRAL_SHIFT_DOWN == 8
    ldd  r0, Z+INTEGRAL+1
    add  \a0, r0
    ldd  r0, Z+INTEGRAL+2
    adc  \a1, r0
    adc  \a2, \t
    adc  \a3, \sign
#else
    ldd  r0, Z+INTEGRAL+2
    add  \a0, r0
    adc  \a1, \t
    adc  \a2, \sign
    adc  \a3, \sign
#endif
#endif
.endm

/*
 * r25:r24 = floor(a / 2^PID_SUM_SHIFT) for an a known to give an int16.
 * The result is bits F..F+15 of a: byte moves for the whole bytes of the
 * shift, and at most four one-bit shifts of three bytes for the rest.
 */
#define SHIFT_BYTES (PID_SUM_SHIFT / 8)
#define SHIFT_BITS (PID_SUM_SHIFT % 8)
.macro EXTRACT_OUTPUT a0, a1, a2, a3
#if SHIFT_BITS == 0
    .if SHIFT_BYTES == 0
    movw r24, \a0
    .else
    mov  r24, \a1
    mov  r25, \a2
    .endif
#elif SHIFT_BITS >= 4
    /* Shift left by 8 − F%8: bits F.. then start a byte higher. */
    .if SHIFT_BYTES == 0
    .rept 8 - SHIFT_BITS
    lsl  \a0
    rol  \a1
    rol  \a2
    .endr
    mov  r24, \a1
    mov  r25, \a2
    .else
    .rept 8 - SHIFT_BITS
    lsl  \a1
    rol  \a2
    rol  \a3
    .endr
    mov  r24, \a2
    mov  r25, \a3
    .endif
#else
    .if SHIFT_BYTES == 0
    .rept SHIFT_BITS
    asr  \a2
    ror  \a1
    ror  \a0
    .endr
    movw r24, \a0
    .else
    .rept SHIFT_BITS
    asr  \a3
    ror  \a2
    ror  \a1
    .endr
    mov  r24, \a1
    mov  r25, \a2
    .endif
#endif
.endm

/* Store the flags in r18, restore r1 and the saved registers, and return. */
.macro RETURN
    std  Z+FLAGS, r18
    clr  r1
    pop  r17
    pop  r16
    pop  r15
    pop  r14
#if SAVED_FACTOR_REGISTERS
    pop  r13
    pop  r12
#endif
    ret
.endm

    .text
    .global pid_step
    .type   pid_step, @function
pid_step:
    movw r30, r24
    /* The flags live in r1 (the zero register, free until the first MUL) until the conditional-integration test. */
    ldd  r1, Z+FLAGS
    sbrc r1, 1
    rjmp .Lspecial
#if SAVED_FACTOR_REGISTERS
    push r12
    push r13
#endif
    push r14
    push r15
    push r16
    push r17

#if PID_DERIVATIVE_ACTION
    /* y(n−1) in r25:r24, y itself on the first step so the derivative does not kick; then the history. */
    ldd  r24, Z+LAST_MEASUREMENT
    ldd  r25, Z+LAST_MEASUREMENT+1
    sbrs r1, 0
    movw r24, r20
#endif
    std  Z+LAST_MEASUREMENT, r20
    std  Z+LAST_MEASUREMENT+1, r21

#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO
    /* The measurement's sign byte, for the P operand below. */
    clr  r27
    sbrc r21, 7
    com  r27
#endif
    /*
     * e = s·(r − y) as r26:r19:r18, with s = −1 for reverse action: the subtraction is simply the
     * other way round. After a 16-bit signed subtraction S = N ⊕ V is the sign of the exact
     * difference, so brge decides the sign byte of the 17-bit result.
     */
    clr  r26
#if PID_REVERSE_ACTING
    movw r18, r20
    sub  r18, r22
    sbc  r19, r23
#else
    movw r18, r22
    sub  r18, r20
    sbc  r19, r21
#endif
    brge 1f
    com  r26
1:
#if PID_DERIVATIVE_ACTION
    /* Δy = s·(y(n−1) − y) as r23:r25:r24, the same way; reverse forms y − y(n−1) in r23:r22. */
#if PID_REVERSE_ACTING
    movw r22, r20
    sub  r22, r24
    sbc  r23, r25
    movw r24, r22
    ldi  r23, 0           /* unlike clr, ldi leaves S alone */
#else
    clr  r23
    sub  r24, r20
    sbc  r25, r21
#endif
    brge 1f
    com  r23
1:
#endif
#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO
    /* Proportional on measurement: P multiplies −y (direct) or y (reverse), in r27:r21:r20. */
#if !PID_REVERSE_ACTING
    NEGATE24 r20, r21, r27
#endif
#define P_OPERAND r20, r21, r27
#else
#define P_OPERAND r18, r19, r26
#endif
    clr  zero

#if PID_INTEGRAL_ACTION
    /*
     * Conditional integration: after an output clamped high (flag bit 2), a positive e is not
     * integrated, and after one clamped low (bit 3) a negative e; for a negative e, bit 3 is moved
     * to bit 2, so one test decides. e = 0 integrates nothing either way.
     */
    sbrc r26, 7
    lsr  r1
    sbrc r1, 2
    rjmp 12f

    /*
     * integral = clamp(integral + I·e, min, max); an increment outside ±2^30 goes to the limit by its
     * sign. The old integral is within the limits, so only the limit on the increment's side can be crossed.
     */
    ldd  FACTOR_LO, Z+I_FACTOR
    ldd  FACTOR_HI, Z+I_FACTOR+1
    MULTIPLY_FACTOR FACTOR_LO, FACTOR_HI, r18, r19, r26, r14, r15, r16, r17
    /*
     * An increment beyond ±2^30 is beyond either limit (|limit| ≤ 2^29), so it skips the addition
     * and alone decides the clamp below.
     */
    bst  r17, 7
    BRANCH_UNLESS_WITHIN_2_30 r17, 11f
    ADD32 INTEGRAL, r14, r15, r16, r17
    /* The limit on the increment's side goes to FACTOR and r1:r0, where a clamp is two movw. */
11: brts 9f
    LOAD32 INTEGRAL_MAX, FACTOR_LO, FACTOR_HI, r0, r1
    COMPARE_REGISTERS r14, r15, r16, r17, FACTOR_LO, FACTOR_HI, r0, r1
    brlt 8f
    rjmp 10f
9:  LOAD32 INTEGRAL_MIN, FACTOR_LO, FACTOR_HI, r0, r1
    COMPARE_REGISTERS r14, r15, r16, r17, FACTOR_LO, FACTOR_HI, r0, r1
    brge 8f
10: movw r14, FACTOR_LO
    movw r16, r0
8:  std  Z+INTEGRAL, r14
    std  Z+INTEGRAL+1, r15
    std  Z+INTEGRAL+2, r16
    std  Z+INTEGRAL+3, r17
12:
#endif

    /* P + D; on signed overflow (V) the true sign is S, and the output is the limit by sign. */
    ldd  FACTOR_LO, Z+P_FACTOR
    ldd  FACTOR_HI, Z+P_FACTOR+1
    MULTIPLY_FACTOR FACTOR_LO, FACTOR_HI, P_OPERAND, r14, r15, r16, r17
    SHIFT_DOWN PID_P_SHIFT_DOWN, r14, r15, r16, r17
#if PID_DERIVATIVE_ACTION
    ldd  r20, Z+D_FACTOR
    ldd  r21, Z+D_FACTOR+1
    MULTIPLY_FACTOR r20, r21, r24, r25, r23, r18, r19, r26, r27
    SHIFT_DOWN PID_D_SHIFT_DOWN, r18, r19, r26, r27
    add  r14, r18
    adc  r15, r19
    adc  r16, r26
    adc  r17, r27
    brvc 3f
    /* Signed overflow: S is the true sign. rjmp, because a branch would not reach in the longest layouts. */
    brge 15f
    rjmp .Lreturn_min
15: rjmp .Lreturn_max
#endif
3:  BRANCH_UNLESS_WITHIN_2_30 r17, 4f

    /* total = P + D + floor(integral / 2^shift), below 2^31 in magnitude; then clamp and round. */
    ADD_INTEGRAL r14, r15, r16, r17, r18, r19
#if PID_SUM_SHIFT == 7
    /*
     * AVR221's scaling: q = floor((total + 64) / 128) = floor(total / 128) + bit 6 of the total.
     * After one left shift floor(total / 128) is bytes 1..3, and the second lsl carries bit 6 in.
     * q fits int16 exactly when its bits 15..23 agree (|total| < 1.5·2^30, so the sign bit agrees
     * with them whenever they do); then two 16-bit compares with the limits decide. T keeps the sign.
     */
    bst  r17, 7
    lsl  r14
    rol  r15
    rol  r16
    rol  r17
    lsl  r14
    adc  r15, zero
    adc  r16, zero
    adc  r17, zero
    mov  r0, r16
    lsl  r0
    sbc  r0, r0
    cp   r0, r17
    brne 13f
    ldd  r18, Z+OUTPUT_MIN
    ldd  r19, Z+OUTPUT_MIN+1
    cp   r15, r18
    cpc  r16, r19
    brlt .Lreturn_min_loaded
    ldd  r18, Z+OUTPUT_MAX
    ldd  r19, Z+OUTPUT_MAX+1
    cp   r18, r15
    cpc  r19, r16
    brlt 14f
    mov  r24, r15
    mov  r25, r16
    ldi  r18, PID_FLAG_HAS_LAST
#else
    COMPARE32 TOTAL_BELOW_MIN, r14, r15, r16, r17
    brlt .Lreturn_min
    COMPARE32 TOTAL_ABOVE_MAX, r14, r15, r16, r17
    brge .Lreturn_max
#if PID_SUM_SHIFT > 0
    /* + 2^(F−1): round half up. The total is below the upper threshold, so nothing overflows. */
    ldi  r18, lo8(1 << (PID_SUM_SHIFT - 1))
    add  r14, r18
#if PID_SUM_SHIFT > 8
    ldi  r18, hi8(1 << (PID_SUM_SHIFT - 1))
    adc  r15, r18
#else
    adc  r15, zero
#endif
    adc  r16, zero
    adc  r17, zero
#endif
    EXTRACT_OUTPUT r14, r15, r16, r17
    ldi  r18, PID_FLAG_HAS_LAST
#endif
.Lreturn:
    RETURN

    /* |P + D| ≥ 2^30: the limit by its sign. Kept near the test, which a branch must reach. */
4:  sbrs r17, 7
    rjmp .Lreturn_max
    rjmp .Lreturn_min

#if PID_SUM_SHIFT == 7
    /* The output at its maximum costs as much as one within the limits: it gets a return of its own. */
14: movw r24, r18
    ldi  r18, PID_FLAG_HAS_LAST | PID_FLAG_ABOVE_MAX
    RETURN
13: brts .Lreturn_min
    rjmp .Lreturn_max
#endif

.Lreturn_min:
    ldd  r18, Z+OUTPUT_MIN
    ldd  r19, Z+OUTPUT_MIN+1
.Lreturn_min_loaded:
    movw r24, r18
    ldi  r18, PID_FLAG_HAS_LAST | PID_FLAG_BELOW_MIN
    rjmp .Lreturn
.Lreturn_max:
    ldd  r18, Z+OUTPUT_MAX
    ldd  r19, Z+OUTPUT_MAX+1
    movw r24, r18
    ldi  r18, PID_FLAG_HAS_LAST | PID_FLAG_ABOVE_MAX
    rjmp .Lreturn

.Lspecial:
    /* Manual mode or a pending gain change: the C step, with the arguments untouched and r1 zero again. */
    clr  r1
#if defined(__AVR_HAVE_JMP_CALL__)
    jmp  pid_step_special
#else
    rjmp pid_step_special
#endif
    .size pid_step, .-pid_step

#endif
