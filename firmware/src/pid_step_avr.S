/*
 * pid_step_avr.S: pid_step() for AVR cores with a hardware multiplier.
 *
 * The same function as the portable C in pid.c, to the bit: the simavr tests
 * compare both against avrpid.model. It exists for speed. Three things make
 * it several times cheaper than what avr-gcc makes of the C:
 * - a factor (0..32767) times a 17-bit difference is four MULs plus a sign
 *   fix, inline, where libgcc's __muluhisi3 costs a call and six MULs;
 * - after the 32-bit P + D addition the V and S flags are the signed overflow
 *   test and the true sign, so no sign-bit arithmetic is needed;
 * - only four call-saved registers are used.
 *
 * Define PID_PORTABLE_C to build the C path on these cores instead.
 *
 * Register use (avr-gcc ABI): r25:r24 state, r23:r22 setpoint,
 * r21:r20 measurement in; r25:r24 result out; r18-r27, r30, r31 and r0 are
 * free; r1 must be zero on return; r14-r17 are saved and restored.
 * Inside: Z = state, e in r26:r19:r18, Δy in r25:r23:r22, r24 = 0,
 * factors in r21:r20, products in r17..r14 and r27:r26:r19:r18.
 */
#if defined(__AVR_HAVE_MUL__) && !defined(PID_PORTABLE_C)

/* pid_state_t layout; pid.c asserts the same offsets with offsetof. */
#define P_FACTOR         0
#define I_FACTOR         2
#define D_FACTOR         4
#define OUTPUT_MIN       6
#define OUTPUT_MAX       8
#define MAX_I_TERM       10
#define INTEGRAL         14
#define INTEGRAL_MIN     18
#define TOTAL_BELOW_MIN  22
#define TOTAL_ABOVE_MAX  26
#define LAST_MEASUREMENT 30
#define HAS_LAST         32

#define zero r24

/*
 * p3:p2:p1:p0 = factor × x, exactly, for a factor fh:fl in 0..32767 and a
 * 17-bit signed x = xs:xh:xl whose top byte xs is 0x00 or 0xFF. The unsigned
 * 16×16 product of fh:fl and xh:xl is below 2^31; a negative x is
 * that product minus factor·2^16.
 */
.macro MULTIPLY_FACTOR fl, fh, xl, xh, xs, p0, p1, p2, p3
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
    sbrs \xs, 7
    rjmp 1f
    sub  \p2, \fl
    sbc  \p3, \fh
1:
.endm

/* Load the int32 at Z+offset into d3:d2:d1:d0. */
.macro LOAD32 offset, d0, d1, d2, d3
    ldd  \d0, Z+\offset
    ldd  \d1, Z+\offset+1
    ldd  \d2, Z+\offset+2
    ldd  \d3, Z+\offset+3
.endm

/* a3:a2:a1:a0 += the int32 at Z+offset. */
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

/* Branch to label unless the int32 with top byte top is within [−2^29, 2^29); clobbers temp. */
.macro BRANCH_UNLESS_WITHIN_2_29 top, temp, label
    mov  \temp, \top
    subi \temp, -0x20
    cpi  \temp, 0x40
    brsh \label
.endm

/* Signed compare of a3:a2:a1:a0 with the int32 at Z+offset; ldd leaves the flags alone. */
.macro COMPARE32 offset, a0, a1, a2, a3
    ldd  r0, Z+\offset
    cp   \a0, r0
    ldd  r0, Z+\offset+1
    cpc  \a1, r0
    ldd  r0, Z+\offset+2
    cpc  \a2, r0
    ldd  r0, Z+\offset+3
    cpc  \a3, r0
.endm

    .text
    .global pid_step
    .type   pid_step, @function
pid_step:
    push r14
    push r15
    push r16
    push r17
    movw r30, r24

    /* e = setpoint − measurement as r26:r19:r18; r27 keeps the measurement's sign byte. */
    movw r18, r22
    clr  r26
    sbrc r23, 7
    com  r26
    clr  r27
    sbrc r21, 7
    com  r27
    sub  r18, r20
    sbc  r19, r21
    sbc  r26, r27

    /* Δy = y(n−1) − y as r25:r23:r22; 0 on the first step, so the derivative does not kick. */
    ldd  r22, Z+LAST_MEASUREMENT
    ldd  r23, Z+LAST_MEASUREMENT+1
    ldd  r24, Z+HAS_LAST
    tst  r24
    brne 2f
    movw r22, r20
    ldi  r24, 1
    std  Z+HAS_LAST, r24
2:  std  Z+LAST_MEASUREMENT, r20
    std  Z+LAST_MEASUREMENT+1, r21
    clr  r25
    sbrc r23, 7
    com  r25
    sub  r22, r20
    sbc  r23, r21
    sbc  r25, r27
    clr  zero

    /*
     * integral = clamp(integral + I·e, −M, M); an increment outside ±2^29 saturates by its sign.
     * The old integral is within ±M, so only the limit on the increment's side can be crossed.
     */
    ldd  r20, Z+I_FACTOR
    ldd  r21, Z+I_FACTOR+1
    MULTIPLY_FACTOR r20, r21, r18, r19, r26, r14, r15, r16, r17
    mov  r21, r17
    BRANCH_UNLESS_WITHIN_2_29 r17, r20, 5f
    ADD32 INTEGRAL, r14, r15, r16, r17
    sbrc r21, 7
    rjmp 9f
    COMPARE32 MAX_I_TERM, r14, r15, r16, r17
    brge 6f
    rjmp 8f
9:  COMPARE32 INTEGRAL_MIN, r14, r15, r16, r17
    brge 8f
    rjmp 7f
5:  sbrs r17, 7
    rjmp 6f
7:  LOAD32 INTEGRAL_MIN, r14, r15, r16, r17
    rjmp 8f
6:  LOAD32 MAX_I_TERM, r14, r15, r16, r17
8:  std  Z+INTEGRAL, r14
    std  Z+INTEGRAL+1, r15
    std  Z+INTEGRAL+2, r16
    std  Z+INTEGRAL+3, r17

    /* P·e + D·Δy; on signed overflow (V) the true sign is S, and the output is the limit by sign. */
    ldd  r20, Z+P_FACTOR
    ldd  r21, Z+P_FACTOR+1
    MULTIPLY_FACTOR r20, r21, r18, r19, r26, r14, r15, r16, r17
    ldd  r20, Z+D_FACTOR
    ldd  r21, Z+D_FACTOR+1
    MULTIPLY_FACTOR r20, r21, r22, r23, r25, r18, r19, r26, r27
    add  r14, r18
    adc  r15, r19
    adc  r16, r26
    adc  r17, r27
    brvc 3f
    brlt .Lreturn_min
    rjmp .Lreturn_max
3:  BRANCH_UNLESS_WITHIN_2_29 r17, r25, 4f

    /* total = P·e + D·Δy + integral, below 2^30 in magnitude; then clamp and round. */
    ADD32 INTEGRAL, r14, r15, r16, r17
    COMPARE32 TOTAL_BELOW_MIN, r14, r15, r16, r17
    brlt .Lreturn_min
    COMPARE32 TOTAL_ABOVE_MAX, r14, r15, r16, r17
    brge .Lreturn_max
    /* floor((total + 64) / 128) fits int16 now: bits 7..22 of total + 64. */
    ldi  r25, 0x40
    add  r14, r25
    adc  r15, zero
    adc  r16, zero
    lsl  r14
    rol  r15
    rol  r16
    mov  r24, r15
    mov  r25, r16
    rjmp .Lreturn

4:  sbrs r17, 7
    rjmp .Lreturn_max
.Lreturn_min:
    ldd  r24, Z+OUTPUT_MIN
    ldd  r25, Z+OUTPUT_MIN+1
    rjmp .Lreturn
.Lreturn_max:
    ldd  r24, Z+OUTPUT_MAX
    ldd  r25, Z+OUTPUT_MAX+1
.Lreturn:
    clr  r1
    pop  r17
    pop  r16
    pop  r15
    pop  r14
    ret
    .size pid_step, .-pid_step

#endif
