/**
 * @file avrpid.h
 * @brief The Arduino library's API header: pid.h, with the general controller or the sketch's own.
 *
 * **The general controller.** Include only this header, set the gains in setup() and step in loop():
 *
 *     #include <avrpid.h>
 *     pid_state_t controller;
 *     void setup() {
 *       pid_gains_t gains = {0};
 *       pid_params_t params;
 *       gains.kp = 2.0f; gains.ti = 0.5f; gains.td = 0.05f; gains.n = 10.0f;
 *       gains.sample_period = 0.01f; gains.b = 1.0f; gains.output_min = 0; gains.output_max = 255;
 *       if (pid_params_from_gains(&params, &gains) == PID_OK) pid_init(&controller, &params);
 *     }
 *     void loop() { ... analogWrite(9, pid_step(&controller, setpoint, measurement)); ... }
 *
 * Its features are the library's (firmware/arduino/general.toml): weights b and c, a derivative
 * filter, clamping anti-windup and a 64-bit integral, with the scaling as run-time data. For reverse
 * action, step with both inputs negated.
 *
 * **A generated header.** Arduino compiles a library without the sketch folder on the include path,
 * so pid.h cannot find a sketch's own pid_config.h by itself. Every sketch file that uses such a
 * controller therefore includes, in this order:
 *
 *     #include <avrpid_constants.h>  // pid.h's constants, which pid_config.h checks itself against
 *     #include "pid_config.h"        // this sketch's controller: avrpid gen pid_config.toml -o pid_config.h
 *     #include <avrpid.h>            // the API: pid_init(), pid_step(), ... (see pid.h)
 *
 * and exactly one C file of the sketch (a .c tab, not the .ino) compiles the implementation with the
 * same three lines and <avrpid_implementation.h> in place of <avrpid.h>. On AVR cores with MOVW a .S
 * tab adds the assembly kernel (<avrpid_kernel.h>), or the C file defines PID_PORTABLE_C first.
 */
#ifndef AVRPID_ARDUINO_H
#define AVRPID_ARDUINO_H

#include "pid.h"

#endif /* AVRPID_ARDUINO_H */
