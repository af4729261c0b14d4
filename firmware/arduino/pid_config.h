/*
 * pid_config.h of the avrpid Arduino library: pid.h includes "pid_config.h", and Arduino finds this
 * file because the sketch folder is not on the include path.
 *
 * A sketch with its own generated header includes it before pid.h, after <avrpid_constants.h>, so the
 * controller is already defined here. Any other unit gets the library's general controller, whose
 * gains the sketch sets in setup() with pid_params_from_gains().
 *
 * The general controller's functions go by their own names (pid_general_*), which the calls below map
 * to: a sketch with its own header that forgot the tab compiling its implementation then fails to link,
 * instead of linking the general controller's code, whose state is laid out differently.
 */
#ifndef AVRPID_PID_CONFIG_H
#ifdef AVRPID_CONSTANTS_H
#error "avrpid: this sketch's pid_config.h is missing or was not included first. Generate it in the sketch folder (avrpid gen pid_config.toml -o pid_config.h), then begin each sketch file that uses avrpid with: #include <avrpid_constants.h>, #include \"pid_config.h\", #include <avrpid.h>. For the general controller, include only <avrpid.h>."
#endif
#include "avrpid_general_config.h"
#define pid_init_l0 pid_general_init_l0
#define pid_step_l0 pid_general_step_l0
#define pid_set_params_l0 pid_general_set_params_l0
#define pid_set_manual_l0 pid_general_set_manual_l0
#define pid_params_from_gains_l0 pid_general_params_from_gains_l0
#define pid_step_special_l0 pid_general_step_special_l0
#define pid_automatic_step_l0 pid_general_automatic_step_l0
#define pid_set_automatic pid_general_set_automatic
#define pid_reset_integrator pid_general_reset_integrator
#define pid_exact_bits pid_general_exact_bits
#define pid_exact_shift_left pid_general_exact_shift_left
#define pid_exact_shift_right pid_general_exact_shift_right
#define pid_exact_add pid_general_exact_add
#define pid_exact_multiply pid_general_exact_multiply
#endif
