/*
 * pid_config.h of the avrpid Arduino library: pid.h includes "pid_config.h", and Arduino finds this
 * file because the sketch folder is not on the include path.
 *
 * A sketch with its own generated header includes it before pid.h, after <avrpid_constants.h>, so the
 * controller is already defined here. Any other unit gets the library's general controller, whose
 * gains the sketch sets in setup() with pid_params_from_gains().
 */
#ifndef AVRPID_PID_CONFIG_H
#ifdef AVRPID_CONSTANTS_H
#error "avrpid: this sketch's pid_config.h is missing or was not included first. Generate it in the sketch folder (avrpid gen pid_config.toml -o pid_config.h), then begin each sketch file that uses avrpid with: #include <avrpid_constants.h>, #include \"pid_config.h\", #include <avrpid.h>. For the general controller, include only <avrpid.h>."
#endif
#include "avrpid_general_config.h"
#endif
