/**
 * @file vector_runner.c
 * @brief Runs pid_step() over input vectors that a simulator writes into RAM.
 *
 * Not part of the library: this is the on-target half of the simavr tests and
 * cycle reports (avrpid.simavr). The host fills the runner_* objects, sets
 * runner_busy, and runs the simulated core until the firmware clears it.
 * Each object is a separate symbol so the host finds it, and the batch size
 * (from the size of runner_outputs), with avr-nm. runner_layout chooses the
 * layout whose functions run and runner_slot the state they run on, so the
 * controllers of one firmware with several are tested as it is linked. Built with RUNNER_WITH_GAINS, it
 * also runs pid_params_from_gains() on runner_gains.
 */
#include <stdint.h>

#include "pid.h"

#define RUNNER_BATCH 32

enum runner_command {
    RUNNER_STEP = 0,
    RUNNER_INIT = 1,
    RUNNER_RESET_INTEGRATOR = 2,
    RUNNER_SET_PARAMS = 3,
    RUNNER_SET_MANUAL = 4,
    RUNNER_SET_AUTOMATIC = 5,
    RUNNER_PARAMS_FROM_GAINS = 6
};

volatile uint8_t runner_busy;
volatile uint8_t runner_layout;
volatile uint8_t runner_slot;
volatile uint8_t runner_command;
volatile uint8_t runner_count;
pid_params_t runner_params;
#ifdef RUNNER_WITH_GAINS
pid_gains_t runner_gains;
#endif
/* What the last pid_set_params() or pid_params_from_gains() returned. */
volatile int8_t runner_status;
int16_t runner_manual_output;
int32_t runner_integral;
int64_t runner_wide_integral;
int16_t runner_setpoints[RUNNER_BATCH];
int16_t runner_measurements[RUNNER_BATCH];
int16_t runner_outputs[RUNNER_BATCH];

/* One state per controller of the header: the ATtiny85's 512 bytes of RAM hold no more. */
#define RUNNER_SLOTS PID_CONTROLLER_COUNT
static pid_state_t controllers[RUNNER_SLOTS];

/* The layout's own function for runner_layout. */
#if PID_LAYOUT_COUNT == 1
#define BY_LAYOUT(function, ...) ((void)layout, function##_l0(__VA_ARGS__))
#elif PID_LAYOUT_COUNT == 2
#define BY_LAYOUT(function, ...) (layout == 0 ? function##_l0(__VA_ARGS__) : function##_l1(__VA_ARGS__))
#elif PID_LAYOUT_COUNT == 3
#define BY_LAYOUT(function, ...)                                      \
    (layout == 0 ? function##_l0(__VA_ARGS__) : layout == 1 ? function##_l1(__VA_ARGS__) \
                                                             : function##_l2(__VA_ARGS__))
#else
#define BY_LAYOUT(function, ...)                                                           \
    (layout == 0 ? function##_l0(__VA_ARGS__) : layout == 1 ? function##_l1(__VA_ARGS__)  \
                 : layout == 2 ? function##_l2(__VA_ARGS__) : function##_l3(__VA_ARGS__))
#endif

int main(void)
{
    for (;;) {
        uint8_t i;
        uint8_t layout;
        pid_state_t *controller;

        while (runner_busy == 0) {
        }
        layout = (runner_layout < PID_LAYOUT_COUNT) ? runner_layout : 0;
        controller = &controllers[runner_slot % RUNNER_SLOTS];
        if (runner_command == RUNNER_INIT) {
            BY_LAYOUT(pid_init, controller, &runner_params);
        } else if (runner_command == RUNNER_RESET_INTEGRATOR) {
            pid_reset_integrator(controller);
        } else if (runner_command == RUNNER_SET_PARAMS) {
            runner_status = BY_LAYOUT(pid_set_params, controller, &runner_params);
        } else if (runner_command == RUNNER_SET_MANUAL) {
            BY_LAYOUT(pid_set_manual, controller, runner_manual_output);
        } else if (runner_command == RUNNER_SET_AUTOMATIC) {
            pid_set_automatic(controller);
        }
#ifdef RUNNER_WITH_GAINS
        if (runner_command == RUNNER_PARAMS_FROM_GAINS) {
            runner_status = BY_LAYOUT(pid_params_from_gains, &runner_params, &runner_gains);
        }
#endif
        for (i = 0; i < runner_count && i < RUNNER_BATCH; i++) {
            runner_outputs[i] = BY_LAYOUT(pid_step, controller, runner_setpoints[i], runner_measurements[i]);
        }
        runner_integral = controller->integral;
#if PID_HAS_WIDE_INTEGRAL
        runner_wide_integral = controller->wide_integral;
#endif
        runner_busy = 0;
    }
}
