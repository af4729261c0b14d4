/*
 * pid_special_kernel.inc: the mode-change step of a layout with the kernel's features (b of 0 or 1,
 * c = 0, no filter, clamping), whichever step runs: its shifts, options and pid_step() for the one
 * implementation in pid.c that every such layout of the firmware shares. Compiled by pid.c once per layout; the names below
 * are that layout's.
 */
#if PID_KERNEL_FEATURES

#define kernel_layout PID_LAYOUT_NAME(kernel_layout)

#if PID_HAS_RUN_TIME_SCALING
#define kernel_proportional_term PID_LAYOUT_NAME(kernel_proportional_term)

/* The P term at any parameters of this layout, for the step of a change of scaling. */
PID_MAYBE_UNUSED static int64_t kernel_proportional_term(const pid_params_t *params, int16_t setpoint,
                                                         int16_t measurement)
{
    return proportional_of(params->p_factor, directed_difference(setpoint, measurement, PID_REVERSE_ACTING),
                           measurement, PID_P_SHIFT_IN(params), PID_LAYOUT_OPTIONS);
}
#define PID_KERNEL_PROPORTIONAL (PID_FIXED_SCALING ? (pid_proportional_t)0 : kernel_proportional_term),
#else
#define PID_KERNEL_PROPORTIONAL
#endif

static const pid_kernel_layout_t kernel_layout = {
    pid_automatic_step, PID_KERNEL_PROPORTIONAL PID_SUM_SHIFT, PID_P_SHIFT_DOWN, PID_D_SHIFT_DOWN,
    PID_INTEGRAL_SHIFT_DOWN, PID_LAYOUT_OPTIONS,
};
#undef PID_KERNEL_PROPORTIONAL

/* Not inlined into the C step: the mode change is not part of the automatic step. */
PID_NOINLINE int16_t pid_step_special(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    return step_special_kernel_layout(state, setpoint, measurement, &kernel_layout);
}

#endif /* PID_KERNEL_FEATURES */
