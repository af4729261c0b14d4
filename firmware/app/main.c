/**
 * @file main.c
 * @brief AVR221's demo application on ATmega328P, configured by pid_config.h.
 *
 * Every sample period T (board.h's Timer0) the main loop reads the setpoint
 * from ADC0 and the measurement from ADC1, runs pid_step() and writes the
 * output to OCR1A (10-bit fast PWM on OC1A, PB1).
 *
 * With controllers named outer and inner, it runs a cascade instead: the
 * timer ticks at the inner loop's period; every PID_OUTER_SAMPLE_PERIOD_US
 * the outer loop reads its setpoint from ADC0 and its measurement from ADC1
 * and sets the inner loop's setpoint; every tick the inner loop reads its
 * measurement from ADC2 and drives OCR1A.
 */
#include <stdint.h>

#include "board.h"
#include "pid.h"

#if defined(PID_OUTER_PARAMS_INIT) && defined(PID_INNER_PARAMS_INIT)
#define DEMO_CASCADE 1
#define DEMO_OUTPUT_MIN PID_INNER_OUTPUT_MIN
#define DEMO_OUTPUT_MAX PID_INNER_OUTPUT_MAX
#if PID_OUTER_SAMPLE_PERIOD_US % PID_INNER_SAMPLE_PERIOD_US != 0
#error "The cascade demo runs the outer loop every N inner samples: make controller.outer's sample_period a whole multiple of controller.inner's"
#endif
#define DEMO_INNER_PER_OUTER (PID_OUTER_SAMPLE_PERIOD_US / PID_INNER_SAMPLE_PERIOD_US)
#elif defined(PID_PARAMS_INIT)
#define DEMO_CASCADE 0
#define DEMO_OUTPUT_MIN PID_OUTPUT_MIN
#define DEMO_OUTPUT_MAX PID_OUTPUT_MAX
#else
#error "The demo app runs one unnamed controller, or a cascade of controllers named outer and inner"
#endif
#if DEMO_OUTPUT_MIN < 0 || DEMO_OUTPUT_MAX > 1023
#error "The demo app writes the output to a 10-bit PWM: set [output] min >= 0 and max <= 1023 and run avrpid gen"
#endif

/* Last values, kept global so a debugger or simulator can watch the loop. */
volatile int16_t pid_demo_setpoint;
volatile int16_t pid_demo_measurement;
volatile int16_t pid_demo_output;
#if DEMO_CASCADE
/* The cascade's outer loop: its measurement and its output, the inner loop's setpoint. */
volatile int16_t pid_demo_outer_measurement;
volatile int16_t pid_demo_outer_output;
#endif

#if DEMO_CASCADE
static pid_state_t outer;
static pid_state_t inner;

static void controllers_init(void)
{
    static const pid_params_t outer_params = PID_OUTER_PARAMS_INIT;
    static const pid_params_t inner_params = PID_INNER_PARAMS_INIT;

    pid_outer_init(&outer, &outer_params);
    pid_inner_init(&inner, &inner_params);
}

static void control_sample(void)
{
    static uint16_t inner_samples;

    if (inner_samples == 0) {
        pid_demo_setpoint = board_adc_read(BOARD_ADC_SETPOINT);
        pid_demo_outer_measurement = board_adc_read(BOARD_ADC_MEASUREMENT);
        pid_demo_outer_output = pid_outer_step(&outer, pid_demo_setpoint, pid_demo_outer_measurement);
    }
    if (++inner_samples >= DEMO_INNER_PER_OUTER) {
        inner_samples = 0;
    }
    pid_demo_measurement = board_adc_read(BOARD_ADC_INNER_MEASUREMENT);
    pid_demo_output = pid_inner_step(&inner, pid_demo_outer_output, pid_demo_measurement);
    board_write_output(pid_demo_output);
}
#else
static pid_state_t controller;

static void controllers_init(void)
{
    static const pid_params_t params = PID_PARAMS_INIT;

    pid_init(&controller, &params);
}

static void control_sample(void)
{
    pid_demo_setpoint = board_adc_read(BOARD_ADC_SETPOINT);
    pid_demo_measurement = board_adc_read(BOARD_ADC_MEASUREMENT);
    pid_demo_output = pid_step(&controller, pid_demo_setpoint, pid_demo_measurement);
    board_write_output(pid_demo_output);
}
#endif

int main(void)
{
    controllers_init();
    board_init((uint16_t)DEMO_OUTPUT_MIN);
    for (;;) {
        board_wait_for_sample();
        control_sample();
    }
}
