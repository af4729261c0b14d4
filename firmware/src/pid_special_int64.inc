/*
 * pid_special_int64.inc: the mode-change step of the layouts pid_terms_int64.inc covers, for their C
 * step and the assembly kernel alike: pid_step() hands over to it in manual mode and after
 * pid_set_params(). Compiled by pid.c once per layout.
 */
#if !PID_KERNEL_LAYOUT

int16_t pid_step_special(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    if (state->flags & PID_FLAG_MANUAL) {
        /* Tracking: the integral that makes the automatic output equal the manual one. It follows the
         * parameters in force, so a pending change has nothing left to take over. */
        int64_t wanted = scale_up(state->manual_output, PID_SUM_SHIFT) -
                         proportional_derivative(state, setpoint, measurement);

        settle_integral(state, scale_up(clamp_int64(wanted, -PID_DECISIVE, PID_DECISIVE), PID_INTEGRAL_SHIFT_DOWN));
        state->flags = PID_FLAG_HAS_LAST | PID_FLAG_MANUAL | PID_FLAG_SPECIAL;
        return state->manual_output;
    }
    if (state->flags & PID_FLAG_RETUNE) {
        int16_t output;
        pid_params_t before;
        int64_t change;

        /* This step with the old gains and the new limits; the integral then takes over the P change. */
        state->flags &= (uint8_t)~(PID_FLAG_RETUNE | PID_FLAG_SPECIAL);
        swap_gains(state);
        before = state->params;
        output = pid_step(state, setpoint, measurement);
        swap_gains(state);
        change = proportional_term(&before, setpoint, measurement) -
                 proportional_term(&state->params, setpoint, measurement);
        add_to_integral(state, change);
        return output;
    }
    state->flags &= (uint8_t)~PID_FLAG_SPECIAL;
    return pid_step(state, setpoint, measurement);
}

#endif /* !PID_KERNEL_LAYOUT */
