/*
 * pid_step_int32.inc: pid_step() of the kernel layouts in portable C, where the assembly kernel does
 * not run (the host, cores without MOVW, PID_PORTABLE_C). It computes what pid_step_avr.S computes,
 * in the same order and form, so avr-gcc's code for it is small. Compiled by pid.c once per layout.
 */
#if PID_KERNEL_LAYOUT && !PID_ASSEMBLY_STEP

#define integrate_within PID_LAYOUT_NAME(integrate_within)

/*
 * integrate() for an integral already within the limits: only the limit on the increment's side can
 * be crossed, so one limit is read and compared, not two.
 */
static int32_t integrate_within(const pid_params_t *params, int32_t integral, int32_t increment)
{
    if (!PID_WITHIN_2_30(increment)) {
        return (increment < 0) ? params->integral_min : params->integral_max;
    }
    /* The sum in each branch, where an analyser knows the increment's sign. */
    if (increment < 0) {
        integral += increment;
        return (integral < params->integral_min) ? params->integral_min : integral;
    }
    integral += increment;
    return (integral > params->integral_max) ? params->integral_max : integral;
}

/*
 * Stops gcc from carrying values loaded before this point past it: values that
 * are cheaper to read again from the state than to keep in saved registers
 * through a multiply. It changes no result, so an analyser (Frama-C defines
 * __FRAMAC__) reads it as nothing.
 */
#if defined(__GNUC__) && !defined(__FRAMAC__)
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
static int16_t pid_automatic_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    pid_difference_t error;
    int32_t sum;
    int32_t integral;

    /*
     * The differences and the history first, so no input lives through a multiply; then D, and P
     * added to it, as the kernel does: only that sum and the error live through the next product,
     * and the clamped integral goes straight into the total.
     */
    error = directed_difference(setpoint, measurement, PID_REVERSE_ACTING);
    sum = kernel_derivative(state, measurement, PID_D_SHIFT_IN(params), PID_REVERSE_ACTING, PID_DERIVATIVE_ACTION);
    state->last_measurement = measurement;
    /* P + D limited to ±2^30 leaves the output as it is: beyond that it is the limit by sign anyway. */
    sum = limited_sum(kernel_proportional(params->p_factor, error, measurement, PID_P_SHIFT_IN(params),
                                          PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO, PID_REVERSE_ACTING),
                      sum);
    /* The flags and the integral are read again here rather than kept in saved registers. */
    PID_COMPILER_BARRIER();
    integral = state->integral;
    if (PID_INTEGRAL_ACTION && !pushes_further(state->flags, error.negative)) {
        integral = integrate_within(params, integral, multiply_difference(params->i_factor, error));
        state->integral = integral;
    }
    PID_COMPILER_BARRIER();
    sum += integral >> PID_INTEGRAL_SHIFT_IN(params);
    /* The flags note a clamped output for the next step's conditional integration. */
#if PID_FIXED_SCALING && PID_SUM_SHIFT == 7
    {
        /*
         * As the kernel does it: with the rounding half and 2^22 added, q + 2^15 is bits 7..22 of
         * the sum, and q fits int16 exactly when that sum lies in [0, 2^23); then two 16-bit
         * compares with the limits decide. |sum| <= 1.5·2^30, so nothing overflows.
         */
        uint32_t offset = (uint32_t)sum + (((uint32_t)1 << 22) + (uint32_t)PID_HALF_STEP_IN(params));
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
    return (int16_t)((sum + PID_HALF_STEP_IN(params)) >> PID_SUM_SHIFT_IN(params));
#endif
below_min:
    state->flags = PID_FLAG_HAS_LAST | PID_FLAG_BELOW_MIN;
    return params->output_min;
above_max:
    state->flags = PID_FLAG_HAS_LAST | PID_FLAG_ABOVE_MAX;
    return params->output_max;
}

#undef PID_COMPILER_BARRIER

#endif /* PID_KERNEL_LAYOUT && !PID_ASSEMBLY_STEP */
