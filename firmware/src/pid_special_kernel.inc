/*
 * pid_special_kernel.inc: the mode-change step of a layout with the kernel's features (b of 0 or 1,
 * c = 0, no filter, clamping), whichever step runs: its shifts, options and pid_step() for the one
 * implementation in pid.c that every such layout of the firmware shares. Compiled by pid.c once per layout; the names below
 * are that layout's.
 */
#if PID_KERNEL_FEATURES

#define kernel_layout PID_LAYOUT_NAME(kernel_layout)

static const pid_kernel_layout_t kernel_layout = {
    pid_step, PID_SUM_SHIFT, PID_P_SHIFT_DOWN, PID_D_SHIFT_DOWN, PID_INTEGRAL_SHIFT_DOWN, PID_LAYOUT_OPTIONS,
};

/* Not inlined into the C step: the mode change is not part of the automatic step. */
PID_NOINLINE int16_t pid_step_special(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    return step_special_kernel_layout(state, setpoint, measurement, &kernel_layout);
}

#endif /* PID_KERNEL_FEATURES */
