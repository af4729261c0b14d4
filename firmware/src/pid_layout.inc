/*
 * pid_layout.inc: a layout's integral update, and its pid_init(), pid_set_params() and pid_set_manual(),
 * which pass the layout's shifts and options, or its mode-change step, to the one shared implementation
 * in pid.c. Compiled by pid.c once per layout (see pid_internal.h); the names below are that layout's.
 */
#define settle_integral PID_LAYOUT_NAME(settle_integral)

/*
 * clamp(value, the integral's limits), stored as the integral. |value| below 2^63 − 2^31: the limits are
 * within 2^29 in the sum's units, so 2^61 in the integral's (PID_INTEGRAL_SHIFT_DOWN <= 32).
 */
PID_INLINE void settle_integral(pid_state_t *state, int64_t value)
{
    if (PID_WIDE_INTEGRAL) {
        settle_wide_integral(state, value);
    } else {
        state->integral = (int32_t)clamp_int64(value, state->params.integral_min, state->params.integral_max);
    }
}

void pid_init(pid_state_t *state, const pid_params_t *params)
{
    init_any_layout(state, params, PID_SUM_SHIFT, PID_INTEGRAL_SHIFT_DOWN, PID_LAYOUT_OPTIONS);
}

/* The two calls that make pid_step() hand over to the mode-change step: each names it, pid_step() does not. */
int16_t pid_step_special(pid_state_t *state, int16_t setpoint, int16_t measurement);

/*
 * pid_step() without the hand-over: what the mode-change step runs, so that no function calls itself,
 * directly or through the state, and an analyser follows every call. The kernel's is its second entry.
 */
#if PID_ASSEMBLY_STEP
int16_t pid_automatic_step(pid_state_t *state, int16_t setpoint, int16_t measurement);
#else
static int16_t pid_automatic_step(pid_state_t *state, int16_t setpoint, int16_t measurement);

/* The C step of every layout the kernel does not run: the hand-over to the mode-change step, then the
 * automatic step (pid_step_int32.inc's or pid_step_int64.inc's). */
int16_t pid_step(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    if (!(state->flags & PID_FLAG_SPECIAL)) {
        return pid_automatic_step(state, setpoint, measurement);
    }
    return hand_over(state, setpoint, measurement);
}
#endif

pid_status_t pid_set_params(pid_state_t *state, const pid_params_t *params)
{
    /* The layout's own shifts are compared with the parameters' where they are fixed, unused elsewhere. */
    return set_params_any_layout(state, params, pid_step_special, PID_SUM_SHIFT, PID_P_SHIFT_DOWN, PID_D_SHIFT_DOWN,
                                 PID_INTEGRAL_SHIFT_DOWN, PID_LAYOUT_OPTIONS);
}

void pid_set_manual(pid_state_t *state, int16_t output)
{
    state->special_step = pid_step_special;
    set_manual_any_layout(state, output);
}
