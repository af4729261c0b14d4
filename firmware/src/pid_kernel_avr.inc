/*
 * pid_kernel_avr.inc: pid_step() for AVR cores, with or without a hardware multiplier.
 *
 * The same function as the C in pid.c, to the bit: the simavr tests
 * compare both against avrpid.model. It exists for speed, and covers the
 * layouts of pid_internal.h with the kernel's features (b of 0 or 1, c = 0,
 * no filter, clamping anti-windup) whose terms are shifted by whole bytes,
 * at any sum scaling and in either direction, with a 32-bit integral or a
 * 64-bit one shifted down by 8 or 16 bits, which 48 bits hold; the shifts
 * and the direction are assembled in from pid_config.h, so they cost
 * nothing at run time. What makes it several times cheaper than avr-gcc's
 * code for the C:
 * - a factor (0..32767) times a 17-bit difference is four MULs plus a sign
 *   fix, inline, where libgcc's __muluhisi3 costs a call and six MULs; on a
 *   core without MUL it is a 16-step shift and add (about 125 cycles) where
 *   libgcc's 32-step __mulsi3 costs up to twice that;
 * - the sign of a difference is the S flag of its 16-bit subtraction. MUL
 *   and MOVW leave S alone, so the product that follows the subtraction
 *   tests it directly; the error's sign is kept in T for its two products;
 * - D is formed first and P added to it, so the integral, once clamped and
 *   stored, is still in registers for the sum; the flags of the 32-bit
 *   additions are the overflow tests (V; after P + D, C is the true sign);
 * - P + D is brought within ±2^30 once, so nothing after it can overflow;
 *   the rounding half, the shifted integral's offset and, for the 1/128
 *   scaling, a 2^22 offset that makes "the output fits int16" one test of
 *   the top bits are a single constant;
 * - one branch on the error's sign takes the integral to its own sign fix,
 *   addition and limit;
 * - the 8- and 16-bit shifts between the terms' scales are byte moves;
 * - only three call-saved registers are used (five with proportional on
 *   measurement, one more on a core without MUL).
 *
 * Define PID_PORTABLE_C to build the C path on these cores instead.
 * Assembled by pid_step_avr.S once per layout; the names below are that layout's.
 *
 * Register use (avr-gcc ABI): r25:r24 state, r23:r22 setpoint,
 * r21:r20 measurement in; r25:r24 result out; r18-r27, r30, r31 and r0 are
 * free; r1 must be zero on return; the registers SAVE pushes are restored.
 * Inside, by the names pid_step_avr.S gives them: Z = state, ERROR (e, its
 * sign in T) where the setpoint came in, DELTA (y(n−1), then Δy), SUM (the D
 * product, then the sum: r27:r26:r19:r18), TERM (the P product, then the
 * integral: r17:r16:r25:r24), FACTOR, LIMIT and BOUND for what is loaded to
 * compare, zero in r15.
 */
#if PID_ASSEMBLY_STEP

#define zero r15

#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO
/* Proportional on measurement keeps y in r21:r20 through the D product: the factors go elsewhere. */
#define D_FACTOR_LO r16
#define D_FACTOR_HI r17
#define P_FACTOR_LO r12
#define P_FACTOR_HI r13
#define SAVES_P_FACTOR 1
#else
#define D_FACTOR_LO r20
#define D_FACTOR_HI r21
#define P_FACTOR_LO r20
#define P_FACTOR_HI r21
#define SAVES_P_FACTOR 0
#endif

#if defined(__AVR_HAVE_MUL__)
#define SAVES_SIGN 0
#else
/* The shift-and-add loop changes S, so a difference's sign is copied out of SREG into r14 first. */
#define SAVES_SIGN 1
#define SIGN_COPY r14
#endif

/*
 * p3:p2:p1:p0 = factor × x, exactly, for a factor fh:fl in 0..32767 and a
 * 17-bit signed x whose low 16 bits are xh:xl. The unsigned 16×16 product of
 * fh:fl and xh:xl is below 2^31; a negative x is that product minus
 * factor·2^16, modulo 2^32 in any order. sign says where x's sign is:
 * S, the S flag still intact from x's subtraction (MUL cores: nothing before
 * the fix changes it); T, the T flag; reg, bit `bit` of register `reg`; or none: the caller
 * makes the fix.
 */
.macro SUBTRACT_FACTOR_IF_NEGATIVE sign, reg, bit, fl, fh, p2, p3
    .ifnc \sign, none
    .ifc \sign, S
    brge 3f
    .endif
    .ifc \sign, T
    brtc 3f
    .endif
    .ifc \sign, reg
    sbrs \reg, \bit
    rjmp 3f
    .endif
    sub  \p2, \fl
    sbc  \p3, \fh
3:
    .endif
.endm

#if defined(__AVR_HAVE_MUL__)
.macro MULTIPLY fl, fh, xl, xh, p0, p1, p2, p3, sign, reg=r0, bit=0
    mul  \fl, \xl
    movw \p0, r0
    mul  \fh, \xh
    movw \p2, r0
    SUBTRACT_FACTOR_IF_NEGATIVE \sign, \reg, \bit, \fl, \fh, \p2, \p3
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
.macro MULTIPLY fl, fh, xl, xh, p0, p1, p2, p3, sign, reg=r0, bit=0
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
    SUBTRACT_FACTOR_IF_NEGATIVE \sign, \reg, \bit, \fl, \fh, \p2, \p3
.endm
#endif

/* A difference's sign, for MULTIPLY: the S flag on MUL cores, else its copy in SIGN_COPY. */
#if SAVES_SIGN
#define DIFFERENCE_SIGN reg, SIGN_COPY, SREG_S
.macro KEEP_DIFFERENCE_SIGN
    in   SIGN_COPY, SREG_ADDRESS
.endm
#else
#define DIFFERENCE_SIGN S
.macro KEEP_DIFFERENCE_SIGN
.endm
#endif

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

/* a3:a2:a1:a0 += the int32 at Z+offset; ldd leaves the flags alone, so V is the signed overflow. */
.macro ADD32 offset, a0, a1, a2, a3
    ldd  r0, Z+\offset
    add  \a0, r0
    ldd  r0, Z+\offset+1
    adc  \a1, r0
    ldd  r0, Z+\offset+2
    adc  \a2, r0
    ldd  r0, Z+\offset+3
    adc  \a3, r0
.endm

/* Signed compare of a3:a2:a1:a0 with b3:b2:b1:b0, for brlt/brge. */
.macro COMPARE_REGISTERS a0, a1, a2, a3, b0, b1, b2, b3
    cp   \a0, \b0
    cpc  \a1, \b1
    cpc  \a2, \b2
    cpc  \a3, \b3
.endm

/* a3:a2:a1:a0 += constant (r16..r31 only), by subtracting its negation; V is the signed overflow. */
.macro ADD_CONSTANT constant, a0, a1, a2, a3
    subi \a0, lo8(-(\constant))
    sbci \a1, hi8(-(\constant))
    sbci \a2, hlo8(-(\constant))
    sbci \a3, hhi8(-(\constant))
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
    movw RESULT_LO, \a0
    .else
    mov  RESULT_LO, \a1
    mov  RESULT_HI, \a2
    .endif
#elif SHIFT_BITS >= 4
    /* Shift left by 8 − F%8: bits F.. then start a byte higher. */
    .if SHIFT_BYTES == 0
    .rept 8 - SHIFT_BITS
    lsl  \a0
    rol  \a1
    rol  \a2
    .endr
    mov  RESULT_LO, \a1
    mov  RESULT_HI, \a2
    .else
    .rept 8 - SHIFT_BITS
    lsl  \a1
    rol  \a2
    rol  \a3
    .endr
    mov  RESULT_LO, \a2
    mov  RESULT_HI, \a3
    .endif
#else
    .if SHIFT_BYTES == 0
    .rept SHIFT_BITS
    asr  \a2
    ror  \a1
    ror  \a0
    .endr
    movw RESULT_LO, \a0
    .else
    .rept SHIFT_BITS
    asr  \a3
    ror  \a2
    ror  \a1
    .endr
    mov  RESULT_LO, \a1
    mov  RESULT_HI, \a2
    .endif
#endif
.endm

/* Load output_min into r21:r20 and compare q = qh:ql with it: brlt then means q < output_min. */
.macro COMPARE_WITH_MIN ql, qh
    ldd  BOUND_LO, Z+OUTPUT_MIN
    ldd  BOUND_HI, Z+OUTPUT_MIN+1
    cp   \ql, BOUND_LO
    cpc  \qh, BOUND_HI
.endm

/* Load output_max into r21:r20 and compare it with q = qh:ql: brlt then means output_max < q. */
.macro COMPARE_WITH_MAX ql, qh
    ldd  BOUND_LO, Z+OUTPUT_MAX
    ldd  BOUND_HI, Z+OUTPUT_MAX+1
    cp   r20, \ql
    cpc  r21, \qh
.endm

#if PID_WIDE_INTEGRAL
/*
 * A 48-bit integral in TERM and INTEGRAL_5:INTEGRAL_4, shifted down by s = 8 or 16: its share of the
 * sum, floor(integral / 2^s), is the four bytes from byte s/8 (within ±2^29), at this offset.
 */
#define SHARE_OFFSET (WIDE_INTEGRAL + PID_INTEGRAL_SHIFT_DOWN / 8)
#if PID_INTEGRAL_SHIFT_DOWN == 16
#define SHARE_0 TERM_2
#define SHARE_1 TERM_3
#define SHARE_2 INTEGRAL_4
#define SHARE_3 INTEGRAL_5
#else
#define SHARE_0 TERM_1
#define SHARE_1 TERM_2
#define SHARE_2 TERM_3
#define SHARE_3 INTEGRAL_4
#endif
#define SHARE SHARE_0, SHARE_1, SHARE_2, SHARE_3

/* With s = 8 the scaled limit's top byte is the sign of the int32 limit at Z+offset: into LIMIT_SIGN. */
.macro LIMIT_SIGN_OF offset
#if PID_INTEGRAL_SHIFT_DOWN == 8
    ldd  LIMIT_SIGN, Z+\offset+3
    lsl  LIMIT_SIGN
    sbc  LIMIT_SIGN, LIMIT_SIGN
#endif
.endm

/* The integral minus limit·2^s, for brge/brlt, the limit the int32 at Z+offset: the s zero bits of the
 * scaled limit cannot borrow, so the subtraction starts at the share. */
.macro COMPARE_INTEGRAL_WITH_SCALED_LIMIT offset
    LIMIT_SIGN_OF \offset
    ldd  r0, Z+\offset
    cp   SHARE_0, r0
    ldd  r0, Z+\offset+1
    cpc  SHARE_1, r0
    ldd  r0, Z+\offset+2
    cpc  SHARE_2, r0
    ldd  r0, Z+\offset+3
    cpc  SHARE_3, r0
#if PID_INTEGRAL_SHIFT_DOWN == 8
    cpc  INTEGRAL_5, LIMIT_SIGN
#endif
.endm

/* limit·2^s minus the integral, for brge/brlt: here the integral's low bytes borrow unless zero. */
.macro COMPARE_SCALED_LIMIT_WITH_INTEGRAL offset
    LIMIT_SIGN_OF \offset
    cp   zero, TERM_0
#if PID_INTEGRAL_SHIFT_DOWN == 16
    cpc  zero, TERM_1
#endif
    ldd  r0, Z+\offset
    cpc  r0, SHARE_0
    ldd  r0, Z+\offset+1
    cpc  r0, SHARE_1
    ldd  r0, Z+\offset+2
    cpc  r0, SHARE_2
    ldd  r0, Z+\offset+3
    cpc  r0, SHARE_3
#if PID_INTEGRAL_SHIFT_DOWN == 8
    cpc  LIMIT_SIGN, INTEGRAL_5
#endif
.endm

/* The integral = limit·2^s, the limit the int32 at Z+offset. */
.macro SCALED_LIMIT offset
    clr  TERM_0
#if PID_INTEGRAL_SHIFT_DOWN == 16
    clr  TERM_1
#endif
    LOAD32 \offset, SHARE
#if PID_INTEGRAL_SHIFT_DOWN == 8
    mov  INTEGRAL_5, INTEGRAL_4
    lsl  INTEGRAL_5
    sbc  INTEGRAL_5, INTEGRAL_5
#endif
.endm
#endif

.macro SAVE
#if SAVES_P_FACTOR
    push r12
    push r13
#endif
#if SAVES_SIGN
    push r14
#endif
    push r15
    push r16
    push r17
.endm

/* Store the flags in r18, restore r1 and the saved registers, and return. */
.macro RETURN
    std  Z+FLAGS, FLAGS_OUT
    clr  r1
    pop  r17
    pop  r16
    pop  r15
#if SAVES_SIGN
    pop  r14
#endif
#if SAVES_P_FACTOR
    pop  r13
    pop  r12
#endif
    ret
.endm

/*
 * The sum is A + floor(integral / 2^s) + K, with s = PID_INTEGRAL_SHIFT_DOWN. For a 32-bit integral
 * and s > 0 the shifted integral goes in as u = floor(integral / 2^s) + 2^(31−s): its top bit
 * flipped, so it is non-negative and needs no sign extension, and K takes the 2^(31−s) back; a 48-bit
 * integral's share is four whole bytes of it, a signed int32. K also holds the rounding half 2^(F−1)
 * and an offset 2^(F+15): then q + 2^15 is bits F..F+15 of the sum, and q fits int16 exactly when
 * bits F+16..31 are clear; the sum is below the range when bit 31 is set and above it when another
 * of them is.
 */
#if PID_INTEGRAL_SHIFT_DOWN == 0 || PID_WIDE_INTEGRAL
#define INTEGRAL_OFFSET 0
#else
#define INTEGRAL_OFFSET (1 << (31 - PID_INTEGRAL_SHIFT_DOWN))
#endif
#if PID_SUM_SHIFT == 0
#define SUM_CONSTANT ((1 << 15) - INTEGRAL_OFFSET)
#else
#define SUM_CONSTANT ((1 << (PID_SUM_SHIFT - 1)) + (1 << (PID_SUM_SHIFT + 15)) - INTEGRAL_OFFSET)
#endif

    .text
    .global pid_step
    .type   pid_step, @function
pid_step:
    movw r30, STATE_LO
    /* The flags live in r1 (the zero register, free until the first MUL) while the history is read. */
    ldd  FLAGS_IN, Z+FLAGS
    sbrc FLAGS_IN, 1
    rjmp LOCAL(special)
LOCAL(automatic):
    SAVE
    /* Before the subtractions: clr changes S. */
    clr  zero

#if PID_DERIVATIVE_ACTION
    /* y(n−1) in DELTA, y itself on the first step so the derivative does not kick; then the history. */
    ldd  DELTA_LO, Z+LAST_MEASUREMENT
    ldd  DELTA_HI, Z+LAST_MEASUREMENT+1
    sbrs FLAGS_IN, 0
    movw DELTA_LO, MEASUREMENT_LO
#endif
    std  Z+LAST_MEASUREMENT, MEASUREMENT_LO
    std  Z+LAST_MEASUREMENT+1, MEASUREMENT_HI

#if PID_INTEGRAL_ACTION || PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ONE
    /*
     * e = s·(r − y) in ERROR, with s = −1 for reverse action: the subtraction the other way round.
     * After a 16-bit signed subtraction S = N ⊕ V is the sign of the exact 17-bit difference; T keeps it.
     */
#if PID_REVERSE_ACTING
    movw r0, SETPOINT_LO
    movw ERROR_LO, MEASUREMENT_LO
    sub  ERROR_LO, r0
    sbc  ERROR_HI, r1
#else
    sub  ERROR_LO, MEASUREMENT_LO
    sbc  ERROR_HI, MEASUREMENT_HI
#endif
    in   r0, SREG_ADDRESS
    bst  r0, SREG_S
#endif

#if PID_DERIVATIVE_ACTION
    /* Δy = s·(y(n−1) − y) in DELTA, its sign in S for the product right after. */
#if PID_REVERSE_ACTING
    movw r0, DELTA_LO
    movw DELTA_LO, MEASUREMENT_LO
    sub  DELTA_LO, r0
    sbc  DELTA_HI, r1
#else
    sub  DELTA_LO, MEASUREMENT_LO
    sbc  DELTA_HI, MEASUREMENT_HI
#endif
    KEEP_DIFFERENCE_SIGN
    ldd  D_FACTOR_LO, Z+D_FACTOR
    ldd  D_FACTOR_HI, Z+D_FACTOR+1
    MULTIPLY D_FACTOR_LO, D_FACTOR_HI, DELTA_LO, DELTA_HI, SUM, DIFFERENCE_SIGN
    SHIFT_DOWN PID_D_SHIFT_DOWN, SUM
#define P_PRODUCT TERM
#else
#define P_PRODUCT SUM
#endif

    /* The P product: of e (b = 1), of −y (proportional on measurement, direct) or of y (reverse). */
    ldd  P_FACTOR_LO, Z+P_FACTOR
    ldd  P_FACTOR_HI, Z+P_FACTOR+1
#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ONE
    MULTIPLY P_FACTOR_LO, P_FACTOR_HI, ERROR_LO, ERROR_HI, P_PRODUCT, T
#elif PID_REVERSE_ACTING
    MULTIPLY P_FACTOR_LO, P_FACTOR_HI, MEASUREMENT_LO, MEASUREMENT_HI, P_PRODUCT, reg, MEASUREMENT_HI, 7
#else
    /* −y = 0 − y as a 16-bit subtraction, so S is its true sign; clr leaves neg's borrow in C. */
    neg  MEASUREMENT_LO
    clr  r0
    sbc  r0, MEASUREMENT_HI
    mov  MEASUREMENT_HI, r0
    KEEP_DIFFERENCE_SIGN
    MULTIPLY P_FACTOR_LO, P_FACTOR_HI, MEASUREMENT_LO, MEASUREMENT_HI, P_PRODUCT, DIFFERENCE_SIGN
#endif
    SHIFT_DOWN PID_P_SHIFT_DOWN, P_PRODUCT

#if PID_DERIVATIVE_ACTION
    /* A = P + D, each below 2^31 in magnitude. */
    add  SUM_0, TERM_0
    adc  SUM_1, TERM_1
    adc  SUM_2, TERM_2
    adc  SUM_3, TERM_3
    brvs 2f
#endif
    /*
     * A beyond ±2^30 outweighs any integral (|integral| ≤ 2^29), so a top byte of 0x40 or 0xC0
     * stands for it, and from here on no sum overflows. lsl leaves V = bit 31 ⊕ bit 30 and C the
     * sign; after a signed overflow of P + D (V above), C is its true sign as well: two
     * non-negative operands never carry out, two negative ones always do. ror puts C on top of 0x40.
     */
    mov  r0, SUM_3
    lsl  r0
    brvc 3f
2:  ldi  SUM_3, 0x81
    ror  SUM_3
3:
LOCAL(sum_formed):

#if PID_INTEGRAL_ACTION
    /*
     * Conditional integration: after an output clamped high (flag bit 2), a positive e is not
     * integrated, and after one clamped low (bit 3) a negative e; for a negative e, bit 3 is moved
     * to bit 2, so one test decides. e = 0 integrates nothing either way.
     */
    ldd  r0, Z+FLAGS
    brtc 1f
    lsr  r0
1:  sbrc r0, 2
    rjmp LOCAL(hold)

    /*
     * B = clamp(integral + I·e, min, max). The old integral is within the limits (|limit| ≤ 2^29)
     * and |I·e| < 2^31, so only the limit on the increment's side (T) can be crossed, and a sum that
     * overflows (V, which ldd leaves alone) is beyond it. One branch on T takes each side to its own
     * sign fix, addition and limit.
     */
    ldd  FACTOR_LO, Z+I_FACTOR
    ldd  FACTOR_HI, Z+I_FACTOR+1
    MULTIPLY FACTOR_LO, FACTOR_HI, ERROR_LO, ERROR_HI, TERM, none
#if PID_WIDE_INTEGRAL
    /*
     * The same in 48 bits: |integral| <= 2^29·2^16 and |I·e| < 2^31, so the sum cannot overflow. The
     * limits are integral_min and integral_max, int32 in the sum's units, with s zero bits below
     * them: for the maximum those bits compare with zero, for the minimum they cannot borrow.
     */
    brts 9f
    ADD32 WIDE_INTEGRAL, TERM
    ldd  INTEGRAL_4, Z+WIDE_INTEGRAL+4
    adc  INTEGRAL_4, zero
    ldd  INTEGRAL_5, Z+WIDE_INTEGRAL+5
    adc  INTEGRAL_5, zero
    COMPARE_SCALED_LIMIT_WITH_INTEGRAL INTEGRAL_MAX
    brge 8f
    SCALED_LIMIT INTEGRAL_MAX
    rjmp 8f

    /* No integration: of B, the bytes the sum takes. Out of line, within the branch's reach. */
LOCAL(hold):
    LOAD32 SHARE_OFFSET, SHARE
    rjmp LOCAL(integral_formed)

    /* The increment is negative or zero: its sign, from the product, extends it. */
9:  sub  TERM_2, FACTOR_LO
    sbc  TERM_3, FACTOR_HI
    mov  EXTENSION, TERM_3
    lsl  EXTENSION
    sbc  EXTENSION, EXTENSION
    ADD32 WIDE_INTEGRAL, TERM
    ldd  INTEGRAL_4, Z+WIDE_INTEGRAL+4
    adc  INTEGRAL_4, EXTENSION
    ldd  INTEGRAL_5, Z+WIDE_INTEGRAL+5
    adc  INTEGRAL_5, EXTENSION
    COMPARE_INTEGRAL_WITH_SCALED_LIMIT INTEGRAL_MIN
    brge 8f
    SCALED_LIMIT INTEGRAL_MIN
8:  std  Z+WIDE_INTEGRAL, TERM_0
    std  Z+WIDE_INTEGRAL+1, TERM_1
    std  Z+WIDE_INTEGRAL+2, TERM_2
    std  Z+WIDE_INTEGRAL+3, TERM_3
    std  Z+WIDE_INTEGRAL+4, INTEGRAL_4
    std  Z+WIDE_INTEGRAL+5, INTEGRAL_5
    /* The 64-bit field's top bytes: the 48-bit value's sign. */
    mov  r0, INTEGRAL_5
    lsl  r0
    sbc  r0, r0
    std  Z+WIDE_INTEGRAL+6, r0
    std  Z+WIDE_INTEGRAL+7, r0
#else
    brts 9f
    ADD32 INTEGRAL, TERM
    LOAD32 INTEGRAL_MAX, LIMIT
    brvs 10f
    COMPARE_REGISTERS TERM, LIMIT
    brlt 8f
    rjmp 10f

    /* No integration: B = the integral. Out of line, within the branch's reach. */
LOCAL(hold):
    LOAD32 INTEGRAL, TERM
    rjmp LOCAL(integral_formed)

9:  sub  TERM_2, FACTOR_LO
    sbc  TERM_3, FACTOR_HI
    ADD32 INTEGRAL, TERM
    LOAD32 INTEGRAL_MIN, LIMIT
    brvs 10f
    COMPARE_REGISTERS TERM, LIMIT
    brge 8f
10: movw TERM_0, LIMIT_0
    movw TERM_2, LIMIT_2
8:  std  Z+INTEGRAL, TERM_0
    std  Z+INTEGRAL+1, TERM_1
    std  Z+INTEGRAL+2, TERM_2
    std  Z+INTEGRAL+3, TERM_3
#endif
#else
    LOAD32 INTEGRAL, TERM
#endif
LOCAL(integral_formed):

    /* The sum: A + K + the shifted integral (see SUM_CONSTANT), below 2^31 in magnitude. */
#if SUM_CONSTANT != 0
    ADD_CONSTANT SUM_CONSTANT, SUM
#endif
#if PID_WIDE_INTEGRAL
    add  SUM_0, SHARE_0
    adc  SUM_1, SHARE_1
    adc  SUM_2, SHARE_2
    adc  SUM_3, SHARE_3
#elif PID_INTEGRAL_SHIFT_DOWN == 0
    add  SUM_0, TERM_0
    adc  SUM_1, TERM_1
    adc  SUM_2, TERM_2
    adc  SUM_3, TERM_3
#elif PID_INTEGRAL_SHIFT_DOWN == 8
    subi TERM_3, 0x80
    add  SUM_0, TERM_1
    adc  SUM_1, TERM_2
    adc  SUM_2, TERM_3
    adc  SUM_3, zero
#else
    subi TERM_3, 0x80
    add  SUM_0, TERM_2
    adc  SUM_1, TERM_3
    adc  SUM_2, zero
    adc  SUM_3, zero
#endif

#if PID_SUM_SHIFT == 7
    /*
     * After one left shift, bytes 1..3 are bits 7..30 of the sum and C is bit 31: the output fits
     * when all of them are clear (Z from rol), is below it when C is set, above it otherwise.
     * Then the output is SUM_2:SUM_1 less the 2^15 offset, and two 16-bit compares decide the limits.
     */
    lsl  SUM_0
    rol  SUM_1
    rol  SUM_2
    rol  SUM_3
    brcs LOCAL(return_min)
    brne LOCAL(return_max)
    subi SUM_2, 0x80
    COMPARE_WITH_MIN SUM_1, SUM_2
    brlt LOCAL(return_min_loaded)
    COMPARE_WITH_MAX SUM_1, SUM_2
    brlt 14f
    mov  RESULT_LO, SUM_1
    mov  RESULT_HI, SUM_2
    ldi  FLAGS_OUT, PID_FLAG_HAS_LAST
#else
    /*
     * q + 2^15 is bits F..F+15 (see SUM_CONSTANT): a set bit 31 is below the range, any set bit from
     * F+16 to 30 above it. Those bits lie in the top byte for F >= 8, in the top two bytes below.
     */
    sbrc SUM_3, 7
    rjmp LOCAL(return_min)
#if PID_SUM_SHIFT >= 8
    mov  TOP_BITS, SUM_3
    andi TOP_BITS, (0xFF << (PID_SUM_SHIFT - 8)) & 0x7F
    brne LOCAL(return_max)
#else
    tst  SUM_3
    brne LOCAL(return_max)
#if PID_SUM_SHIFT == 0
    tst  SUM_2
#else
    mov  TOP_BITS, SUM_2
    andi TOP_BITS, (0xFF << PID_SUM_SHIFT) & 0xFF
#endif
    brne LOCAL(return_max)
#endif
    EXTRACT_OUTPUT SUM
    subi RESULT_HI, 0x80
    COMPARE_WITH_MIN RESULT_LO, RESULT_HI
    brlt LOCAL(return_min_loaded)
    COMPARE_WITH_MAX RESULT_LO, RESULT_HI
    /* The result is in place already: the in-range case branches, so that it and the maximum cost the same. */
    brge 15f
    movw RESULT_LO, BOUND_LO
    ldi  FLAGS_OUT, PID_FLAG_HAS_LAST | PID_FLAG_ABOVE_MAX
    RETURN
15: ldi  FLAGS_OUT, PID_FLAG_HAS_LAST
#endif
LOCAL(return):
    RETURN

#if PID_SUM_SHIFT == 7
    /* The output at its maximum costs as much as one within the limits: it gets a return of its own. */
14: movw RESULT_LO, BOUND_LO
    ldi  FLAGS_OUT, PID_FLAG_HAS_LAST | PID_FLAG_ABOVE_MAX
    RETURN
#endif

LOCAL(return_min):
    ldd  BOUND_LO, Z+OUTPUT_MIN
    ldd  BOUND_HI, Z+OUTPUT_MIN+1
LOCAL(return_min_loaded):
    movw RESULT_LO, BOUND_LO
    ldi  FLAGS_OUT, PID_FLAG_HAS_LAST | PID_FLAG_BELOW_MIN
    rjmp LOCAL(return)
LOCAL(return_max):
    ldd  BOUND_LO, Z+OUTPUT_MAX
    ldd  BOUND_HI, Z+OUTPUT_MAX+1
    movw RESULT_LO, BOUND_LO
    ldi  FLAGS_OUT, PID_FLAG_HAS_LAST | PID_FLAG_ABOVE_MAX
    rjmp LOCAL(return)

LOCAL(special):
    /*
     * Manual mode or a pending gain change: the C step that pid_set_manual() or pid_set_params() stored,
     * with the arguments untouched and r1 zero again. Reached through the state, not by name, so that a
     * firmware calling neither links none of it. Z is the state until both bytes are read.
     */
    clr  r1
    ldd  r0, Z+SPECIAL_STEP
    ldd  r31, Z+SPECIAL_STEP+1
    mov  r30, r0
    ijmp
    .size pid_step, .-pid_step

    /*
     * pid_automatic_step(): pid_step() past the hand-over, for the mode-change step, so that no function
     * calls itself. In its own section: a firmware with no mode change links none of it.
     */
    .section .text.pid_automatic_step, "ax", @progbits
    .global pid_automatic_step
    .type   pid_automatic_step, @function
pid_automatic_step:
    movw r30, STATE_LO
    ldd  FLAGS_IN, Z+FLAGS
    XJMP LOCAL(automatic)
    .size pid_automatic_step, .-pid_automatic_step
    .text


/* The next layout's pass defines these anew. */
.purgem SUBTRACT_FACTOR_IF_NEGATIVE
.purgem MULTIPLY
.purgem KEEP_DIFFERENCE_SIGN
.purgem SHIFT_DOWN
.purgem LOAD32
.purgem ADD32
.purgem COMPARE_REGISTERS
.purgem ADD_CONSTANT
.purgem EXTRACT_OUTPUT
.purgem COMPARE_WITH_MIN
.purgem COMPARE_WITH_MAX
.purgem SAVE
.purgem RETURN
#if PID_WIDE_INTEGRAL
.purgem LIMIT_SIGN_OF
.purgem COMPARE_INTEGRAL_WITH_SCALED_LIMIT
.purgem COMPARE_SCALED_LIMIT_WITH_INTEGRAL
.purgem SCALED_LIMIT
#undef SHARE_OFFSET
#undef SHARE_0
#undef SHARE_1
#undef SHARE_2
#undef SHARE_3
#undef SHARE
#endif
#undef zero
#undef D_FACTOR_LO
#undef D_FACTOR_HI
#undef P_FACTOR_LO
#undef P_FACTOR_HI
#undef SAVES_P_FACTOR
#undef SAVES_SIGN
#undef SIGN_COPY
#undef DIFFERENCE_SIGN
#undef SHIFT_BYTES
#undef SHIFT_BITS
#undef INTEGRAL_OFFSET
#undef SUM_CONSTANT
#undef P_PRODUCT

#endif
