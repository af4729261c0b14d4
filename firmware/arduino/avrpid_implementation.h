/**
 * @file avrpid_implementation.h
 * @brief pid.c as a header: include it in exactly one C file of the sketch (a .c tab), after the
 *        sketch's pid_config.h:
 *
 *     #include <avrpid_constants.h>
 *     #include "pid_config.h"
 *     #include <avrpid_implementation.h>
 *
 * Arduino compiles the library's own units without the sketch's header (they are the general
 * controller's, under other names), so this file is where pid_init(), pid_step() and the rest get
 * compiled, once, with this sketch's configuration. On AVR cores with MOVW the layouts the assembly kernel implements take pid_step()
 * from a .S tab that includes <avrpid_kernel.h>; define PID_PORTABLE_C before the includes instead to
 * compile the portable C step (about 360 cycles on an ATmega328P instead of about 200).
 */
#ifndef AVRPID_IMPLEMENTATION_H
#define AVRPID_IMPLEMENTATION_H

#ifdef __cplusplus
/* A compile error, not an #error: Arduino's library detection preprocesses every file as C++. */
typedef char avrpid_implementation_h_belongs_in_a_c_file_of_the_sketch_not_in_a_cpp_or_ino_file[-1];
#else
#include "pid.c.inc"
#include "pid_gains.c.inc"
#endif

#endif /* AVRPID_IMPLEMENTATION_H */
