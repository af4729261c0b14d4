/*
 * pid_step_int64.inc: pid_step() in C of the layouts pid_terms_int64.inc covers, where the assembly
 * kernel does not run: every such layout but those with the kernel's features and a 48-bit integral,
 * on AVR cores. Compiled by pid.c once per layout.
 */
#if !PID_KERNEL_LAYOUT && !PID_ASSEMBLY_STEP

static int16_t pid_automatic_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    int32_t error = PID_DIRECTION((int32_t)setpoint - measurement);
    int32_t limited;
    int32_t total;

    limited = limited_terms(state, setpoint, measurement);
    if (PID_ANTI_WINDUP == PID_ANTI_WINDUP_BACK_CALCULATION ||
        (PID_INTEGRAL_ACTION && !pushes_further(state->flags, (uint8_t)(error < 0)))) {
        integrate_increment(state, multiply_difference(params->i_factor,
                                                       directed_difference(setpoint, measurement, PID_REVERSE_ACTING)));
    }
    /* |limited| <= 2^30 and the shifted integral within ±2^29: below 2^31. */
    total = limited + integral_in_sum(state);
#if PID_ANTI_WINDUP == PID_ANTI_WINDUP_BACK_CALCULATION
    {
        /* The output limits in the sum's units, min·2^F and max·2^F (the thresholds without their
         * rounding), are below 2^28, so |excess| < 2^31. */
        int32_t excess = clamp_int32(total, state->total_below_min + PID_HALF_STEP_IN(params),
                                     state->total_above_max + PID_HALF_STEP_IN(params) -
                                         ((int32_t)1 << PID_SUM_SHIFT_IN(params))) - total;
        int32_t correction = scale_by_fraction(clamp_int32(excess, -PID_DECISIVE, PID_DECISIVE),
                                               params->tracking_factor);

        add_scaled(state, correction);
    }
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
    return (int16_t)((total + PID_HALF_STEP_IN(params)) >> PID_SUM_SHIFT_IN(params));
}

#endif /* !PID_KERNEL_LAYOUT && !PID_ASSEMBLY_STEP */
