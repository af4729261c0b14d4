/**
 * @file pid_config_check.h
 * @brief Included by pid.h after pid_config.h: a hand-written or stale header that lacks a layout
 *        macro must not compile with that feature silently off, so every macro of every layout is
 *        checked by name.
 */
#ifndef AVRPID_PID_CONFIG_CHECK_H
#define AVRPID_PID_CONFIG_CHECK_H

#if !defined(PID_LAYOUT_COUNT) || PID_LAYOUT_COUNT < 1 || PID_LAYOUT_COUNT > 4
#error "pid_config.h must define PID_LAYOUT_COUNT, 1..4: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif


/* Layout 0 */
#if !defined(PID_L0_SUM_SHIFT)
#error "pid_config.h does not define PID_L0_SUM_SHIFT: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_P_SHIFT_DOWN)
#error "pid_config.h does not define PID_L0_P_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_D_SHIFT_DOWN)
#error "pid_config.h does not define PID_L0_D_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_INTEGRAL_SHIFT_DOWN)
#error "pid_config.h does not define PID_L0_INTEGRAL_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_WIDE_INTEGRAL)
#error "pid_config.h does not define PID_L0_WIDE_INTEGRAL: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_INTEGRAL_ACTION)
#error "pid_config.h does not define PID_L0_INTEGRAL_ACTION: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_DERIVATIVE_ACTION)
#error "pid_config.h does not define PID_L0_DERIVATIVE_ACTION: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_REVERSE_ACTING)
#error "pid_config.h does not define PID_L0_REVERSE_ACTING: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_SETPOINT_WEIGHT_P)
#error "pid_config.h does not define PID_L0_SETPOINT_WEIGHT_P: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_SETPOINT_WEIGHT_D)
#error "pid_config.h does not define PID_L0_SETPOINT_WEIGHT_D: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_DERIVATIVE_FILTER)
#error "pid_config.h does not define PID_L0_DERIVATIVE_FILTER: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_ANTI_WINDUP)
#error "pid_config.h does not define PID_L0_ANTI_WINDUP: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if !defined(PID_L0_FIXED_SCALING)
#error "pid_config.h does not define PID_L0_FIXED_SCALING: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif

/* Layout 1 */
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_SUM_SHIFT)
#error "pid_config.h does not define PID_L1_SUM_SHIFT: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_P_SHIFT_DOWN)
#error "pid_config.h does not define PID_L1_P_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_D_SHIFT_DOWN)
#error "pid_config.h does not define PID_L1_D_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_INTEGRAL_SHIFT_DOWN)
#error "pid_config.h does not define PID_L1_INTEGRAL_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_WIDE_INTEGRAL)
#error "pid_config.h does not define PID_L1_WIDE_INTEGRAL: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_INTEGRAL_ACTION)
#error "pid_config.h does not define PID_L1_INTEGRAL_ACTION: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_DERIVATIVE_ACTION)
#error "pid_config.h does not define PID_L1_DERIVATIVE_ACTION: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_REVERSE_ACTING)
#error "pid_config.h does not define PID_L1_REVERSE_ACTING: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_SETPOINT_WEIGHT_P)
#error "pid_config.h does not define PID_L1_SETPOINT_WEIGHT_P: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_SETPOINT_WEIGHT_D)
#error "pid_config.h does not define PID_L1_SETPOINT_WEIGHT_D: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_DERIVATIVE_FILTER)
#error "pid_config.h does not define PID_L1_DERIVATIVE_FILTER: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_ANTI_WINDUP)
#error "pid_config.h does not define PID_L1_ANTI_WINDUP: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 1 && !defined(PID_L1_FIXED_SCALING)
#error "pid_config.h does not define PID_L1_FIXED_SCALING: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif

/* Layout 2 */
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_SUM_SHIFT)
#error "pid_config.h does not define PID_L2_SUM_SHIFT: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_P_SHIFT_DOWN)
#error "pid_config.h does not define PID_L2_P_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_D_SHIFT_DOWN)
#error "pid_config.h does not define PID_L2_D_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_INTEGRAL_SHIFT_DOWN)
#error "pid_config.h does not define PID_L2_INTEGRAL_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_WIDE_INTEGRAL)
#error "pid_config.h does not define PID_L2_WIDE_INTEGRAL: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_INTEGRAL_ACTION)
#error "pid_config.h does not define PID_L2_INTEGRAL_ACTION: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_DERIVATIVE_ACTION)
#error "pid_config.h does not define PID_L2_DERIVATIVE_ACTION: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_REVERSE_ACTING)
#error "pid_config.h does not define PID_L2_REVERSE_ACTING: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_SETPOINT_WEIGHT_P)
#error "pid_config.h does not define PID_L2_SETPOINT_WEIGHT_P: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_SETPOINT_WEIGHT_D)
#error "pid_config.h does not define PID_L2_SETPOINT_WEIGHT_D: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_DERIVATIVE_FILTER)
#error "pid_config.h does not define PID_L2_DERIVATIVE_FILTER: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_ANTI_WINDUP)
#error "pid_config.h does not define PID_L2_ANTI_WINDUP: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 2 && !defined(PID_L2_FIXED_SCALING)
#error "pid_config.h does not define PID_L2_FIXED_SCALING: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif

/* Layout 3 */
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_SUM_SHIFT)
#error "pid_config.h does not define PID_L3_SUM_SHIFT: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_P_SHIFT_DOWN)
#error "pid_config.h does not define PID_L3_P_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_D_SHIFT_DOWN)
#error "pid_config.h does not define PID_L3_D_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_INTEGRAL_SHIFT_DOWN)
#error "pid_config.h does not define PID_L3_INTEGRAL_SHIFT_DOWN: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_WIDE_INTEGRAL)
#error "pid_config.h does not define PID_L3_WIDE_INTEGRAL: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_INTEGRAL_ACTION)
#error "pid_config.h does not define PID_L3_INTEGRAL_ACTION: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_DERIVATIVE_ACTION)
#error "pid_config.h does not define PID_L3_DERIVATIVE_ACTION: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_REVERSE_ACTING)
#error "pid_config.h does not define PID_L3_REVERSE_ACTING: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_SETPOINT_WEIGHT_P)
#error "pid_config.h does not define PID_L3_SETPOINT_WEIGHT_P: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_SETPOINT_WEIGHT_D)
#error "pid_config.h does not define PID_L3_SETPOINT_WEIGHT_D: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_DERIVATIVE_FILTER)
#error "pid_config.h does not define PID_L3_DERIVATIVE_FILTER: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_ANTI_WINDUP)
#error "pid_config.h does not define PID_L3_ANTI_WINDUP: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif
#if PID_LAYOUT_COUNT > 3 && !defined(PID_L3_FIXED_SCALING)
#error "pid_config.h does not define PID_L3_FIXED_SCALING: regenerate it with avrpid gen CONFIG -o pid_config.h"
#endif

#endif /* AVRPID_PID_CONFIG_CHECK_H */
