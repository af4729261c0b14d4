/*
 * pid_special_int64.inc: the mode-change step of the layouts with weights, the filter or
 * back-calculation: pid_step() hands over to it in manual mode and after pid_set_params(). Compiled by
 * pid.c once per layout; the names below are that layout's.
 */
#if !PID_KERNEL_FEATURES

#define add_scaled PID_LAYOUT_NAME(add_scaled)
#define add_to_integral PID_LAYOUT_NAME(add_to_integral)

/*
 * The integral plus value·2^PID_INTEGRAL_SHIFT_DOWN for |value| <= 2^30, value in the sum's units: a
 * 32-bit integral by integrate_scaled(), a 64-bit one in int64 (|integral| <= 2^61 and the shifted value
 * <= 2^62: below 2^63).
 */
static void add_scaled(pid_state_t *state, int32_t value)
{
#if PID_WIDE_INTEGRAL
    settle_integral(state, state->wide_integral + scale_up(value, PID_INTEGRAL_SHIFT_IN(&state->params)));
#else
    state->integral = integrate_scaled(&state->params, state->integral, value,
                                       PID_INTEGRAL_SHIFT_IN(&state->params));
#endif
}

/* add_scaled() for any int64 value: one beyond ±2^30 takes the integral to the same limit as ±2^30. */
static void add_to_integral(pid_state_t *state, int64_t value)
{
    add_scaled(state, (int32_t)clamp_int64(value, -PID_DECISIVE, PID_DECISIVE));
}

int16_t pid_step_special(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
#if PID_HAS_RUN_TIME_SCALING
    if (scaling_pending(state, PID_LAYOUT_OPTIONS)) {
        if (!(state->flags & PID_FLAG_MANUAL)) {
            return change_scaling(state, setpoint, measurement, pid_automatic_step, proportional_term,
                                  PID_LAYOUT_OPTIONS);
        }
        move_history(state, PID_LAYOUT_OPTIONS);
    }
#endif
    if (state->flags & PID_FLAG_MANUAL) {
        /* Tracking: the integral that makes the automatic output equal the manual one. It follows the
         * parameters in force, so a pending change has nothing left to take over. P + D limited to
         * ±2^30 gives the same integral: beyond that the wanted one is past the limit by its sign
         * (|manual_output|·2^F <= 2^28), as the exact one is. */
        int64_t wanted = scale_up(state->manual_output, PID_SUM_SHIFT_IN(&state->params)) -
                         limited_terms(state, setpoint, measurement);

        settle_integral(state, scale_up(clamp_int64(wanted, -PID_DECISIVE, PID_DECISIVE),
                                        PID_INTEGRAL_SHIFT_IN(&state->params)));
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
        output = pid_automatic_step(state, setpoint, measurement);
        swap_gains(state);
        change = proportional_term(&before, setpoint, measurement) -
                 proportional_term(&state->params, setpoint, measurement);
        add_to_integral(state, change);
        return output;
    }
    state->flags &= (uint8_t)~PID_FLAG_SPECIAL;
    return pid_automatic_step(state, setpoint, measurement);
}

#endif /* !PID_KERNEL_FEATURES */
