/*
 * pid_step_avr.S: the assembly kernel's implementation unit. Assemble it beside pid.c on AVR; it
 * assembles pid_kernel_avr.inc once for each layout of pid_config.h that the kernel implements, and
 * nothing for the others (or with PID_PORTABLE_C).
 */
#include "pid_internal.h"

/* pid_state_t's layout (pid_internal.h's offsets, which pid.c checks with offsetof). */
#define P_FACTOR         PID_OFFSET_P_FACTOR
#define I_FACTOR         PID_OFFSET_I_FACTOR
#define D_FACTOR         PID_OFFSET_D_FACTOR
#define OUTPUT_MIN       PID_OFFSET_OUTPUT_MIN
#define OUTPUT_MAX       PID_OFFSET_OUTPUT_MAX
#define INTEGRAL_MIN     PID_OFFSET_INTEGRAL_MIN
#define INTEGRAL_MAX     PID_OFFSET_INTEGRAL_MAX
#define INTEGRAL         PID_OFFSET_INTEGRAL
#define LAST_MEASUREMENT PID_OFFSET_LAST_MEASUREMENT
#define FLAGS            PID_OFFSET_FLAGS
#define SPECIAL_STEP     PID_OFFSET_SPECIAL_STEP
#define WIDE_INTEGRAL    PID_OFFSET_WIDE_INTEGRAL

/* The status register's I/O address and its S (sign) bit, as in avr-libc's <avr/io.h>. */
#define SREG_ADDRESS 0x3F
#define SREG_S       4

/*
 * Named registers, so that an instruction says what it works on. avr-gcc's calling convention: the
 * arguments arrive and the result leaves in these.
 */
#define STATE_LO       r24
#define SETPOINT_LO    r22
#define SETPOINT_HI    r23
#define MEASUREMENT_LO r20
#define MEASUREMENT_HI r21
#define RESULT_LO      r24
#define RESULT_HI      r25
/* The kernel's: each name is a role, and roles that follow each other share registers. */
#define FLAGS_IN       r1  /* the state's flags, read before r1 is needed as zero again */
#define FLAGS_OUT      r18 /* the flags RETURN stores */
#define ERROR_LO       r22 /* e, computed over the setpoint */
#define ERROR_HI       r23
#define DELTA_LO       r24 /* y(n−1), then Δy */
#define DELTA_HI       r25
#define FACTOR_LO      r20 /* the I factor */
#define FACTOR_HI      r21
#define SUM_0          r18 /* the D product, then P + D, then the whole sum */
#define SUM_1          r19
#define SUM_2          r26
#define SUM_3          r27
#define SUM            SUM_0, SUM_1, SUM_2, SUM_3
#define TERM_0         r24 /* the P product, then the integral */
#define TERM_1         r25
#define TERM_2         r16
#define TERM_3         r17
#define TERM           TERM_0, TERM_1, TERM_2, TERM_3
#define INTEGRAL_4     r22 /* a 48-bit integral: its bytes above TERM */
#define INTEGRAL_5     r23
#define EXTENSION      r1  /* a negative increment's sign, 0 or 0xFF, for the 48-bit addition */
#define LIMIT_SIGN     r1  /* then a limit's, with an integral shifted by 8 */
#define LIMIT_0        r20 /* an integral limit */
#define LIMIT_1        r21
#define LIMIT_2        r22
#define LIMIT_3        r23
#define LIMIT          LIMIT_0, LIMIT_1, LIMIT_2, LIMIT_3
#define BOUND_LO       r20 /* an output limit */
#define BOUND_HI       r21
#define TOP_BITS       r20 /* the sum's bits above the output, masked */

/* A jump anywhere in flash: jmp where the core has it, else rjmp (as avr-libc's XJMP). */
#if defined(__AVR_HAVE_JMP_CALL__)
#define XJMP jmp
#else
#define XJMP rjmp
#endif

/* A label local to the layout being assembled. */
#define LOCAL(name) PID_EXPANDED_PASTE3(.L, name##_l, PID_LAYOUT_INDEX)

#define PID_LAYOUT_INDEX 0
#include "pid_kernel_avr.inc"
#undef PID_LAYOUT_INDEX

#if PID_LAYOUT_COUNT > 1
#define PID_LAYOUT_INDEX 1
#include "pid_kernel_avr.inc"
#undef PID_LAYOUT_INDEX
#endif

#if PID_LAYOUT_COUNT > 2
#define PID_LAYOUT_INDEX 2
#include "pid_kernel_avr.inc"
#undef PID_LAYOUT_INDEX
#endif

#if PID_LAYOUT_COUNT > 3
#define PID_LAYOUT_INDEX 3
#include "pid_kernel_avr.inc"
#undef PID_LAYOUT_INDEX
#endif
