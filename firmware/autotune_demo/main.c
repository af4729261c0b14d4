/**
 * @file main.c
 * @brief The autotuning demo on ATmega328P: a relay experiment finds the loop's gains, then the PID runs
 *        with them.
 *
 * Every sample period (board.h's Timer0) it reads the setpoint from ADC0 and the
 * measurement from ADC1, and writes the output to OCR1A. The first sample's measurement starts the
 * tune (the plant at rest); then pid_autotune_step() drives the output, with the controller in manual
 * mode following it. When the tune is done, the rule's gains are computed (pid_autotune_gains), at the
 * next sample they become parameters on the device (pid_params_from_gains) and the controller takes them
 * bumplessly (pid_set_params, pid_set_automatic), then runs every sample. After an abort the output stays at the
 * safe value. Either way the tune's report line goes out on USART0, a character per sample.
 *
 * The build passes the experiment as PID_DEMO_AUTOTUNE_INIT (a pid_autotune_config_t initialiser), the
 * rule as PID_DEMO_AUTOTUNE_RULE, and the controller's structure as PID_DEMO_GAINS_INIT (a pid_gains_t
 * initialiser whose gains the tune fills in).
 */
#include <stdint.h>

#include "board.h"
#include "pid.h"
#include "pid_autotune.h"

#if !defined(PID_PARAMS_INIT) || !defined(PID_DEMO_AUTOTUNE_INIT) || !defined(PID_DEMO_AUTOTUNE_RULE) || \
    !defined(PID_DEMO_GAINS_INIT)
#error "Build the autotuning demo through the processor-in-the-loop: it passes the experiment and the rule"
#endif

/* What the tune is doing, for a debugger or simulator: a PID_AUTOTUNE_* status, or 0xFF before it starts. */
volatile uint8_t pid_demo_tune_status = 0xFF;
/* 1 once the tuned controller runs. */
volatile uint8_t pid_demo_tuned;
volatile int16_t pid_demo_setpoint;
volatile int16_t pid_demo_measurement;
volatile int16_t pid_demo_output;

static const pid_autotune_config_t experiment = PID_DEMO_AUTOTUNE_INIT;
static pid_autotune_t tuner;
static pid_state_t controller;
static char report[PID_AUTOTUNE_REPORT_MAX + 2];
static uint8_t report_sent;
static uint8_t report_length;

/* The tuned gains, from the end of a finished tune to the hand-over at the next sample. */
static pid_gains_t tuned_gains = PID_DEMO_GAINS_INIT;
static uint8_t hand_over_due;

/*
 * The tune has ended: its report goes out, and where it is done its gains are computed now and become
 * parameters at the next sample, so that each half of the work fits in a sample period.
 */
static void tune_ended(uint8_t status)
{
    report_length = pid_autotune_report(&tuner, report);
    report[report_length++] = '\n';
    hand_over_due = status == PID_AUTOTUNE_DONE &&
                    pid_autotune_gains(&tuner, PID_DEMO_AUTOTUNE_RULE, &tuned_gains) == PID_AUTOTUNE_DONE;
}

/*
 * The controller takes the tuned gains, bumplessly. Where the device refuses them (pid_params_from_gains()
 * or pid_set_params() fails), pid_demo_tuned stays 0 and the output goes to the safe value, as after an
 * abort.
 */
static void hand_over(void)
{
    pid_params_t params;

    if (pid_params_from_gains(&params, &tuned_gains) == PID_OK && pid_set_params(&controller, &params) == PID_OK) {
        pid_set_automatic(&controller);
        pid_demo_tuned = 1;
    }
}

static int16_t control_sample(void)
{
    pid_demo_setpoint = board_adc_read(BOARD_ADC_SETPOINT);
    pid_demo_measurement = board_adc_read(BOARD_ADC_MEASUREMENT);
    if (pid_demo_tune_status == 0xFF) {
        /* The first sample's measurement is the plant at rest. */
        pid_demo_tune_status = pid_autotune_start(&tuner, &experiment, pid_demo_measurement);
        if (pid_demo_tune_status != PID_AUTOTUNE_RUNNING) {
            tune_ended(pid_demo_tune_status);
        }
    }
    if (pid_demo_tune_status == PID_AUTOTUNE_RUNNING) {
        int16_t output = pid_autotune_step(&tuner, pid_demo_measurement);

        /* The controller follows the relay in manual mode, so the hand-over is bumpless. */
        pid_set_manual(&controller, output);
        (void)pid_step(&controller, pid_demo_setpoint, pid_demo_measurement);
        pid_demo_tune_status = pid_autotune_status(&tuner);
        if (pid_demo_tune_status != PID_AUTOTUNE_RUNNING) {
            tune_ended(pid_demo_tune_status);
        }
        return output;
    }
    if (hand_over_due) {
        /* Still in manual mode at the relay's centre for this sample. */
        int16_t output = pid_step(&controller, pid_demo_setpoint, pid_demo_measurement);

        hand_over_due = 0;
        hand_over();
        return output;
    }
    if (pid_demo_tuned) {
        return pid_step(&controller, pid_demo_setpoint, pid_demo_measurement);
    }
    return experiment.safe_output;
}

int main(void)
{
    static const pid_params_t params = PID_PARAMS_INIT;

    pid_init(&controller, &params);
    board_init((uint16_t)experiment.safe_output);
    board_uart_init();
    for (;;) {
        board_wait_for_sample();
        pid_demo_output = control_sample();
        board_write_output(pid_demo_output);
        if (report_sent < report_length && board_uart_try_put(report[report_sent])) {
            report_sent++;
        }
    }
}
