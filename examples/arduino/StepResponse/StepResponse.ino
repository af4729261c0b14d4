/*
 * StepResponse: avrpid in an Arduino sketch, with the sketch's own controller configuration.
 *
 * The controller is described in pid_config.toml; its header is generated into this folder, before
 * the first compile and after every change of the TOML (`python3 -m pip install .` in the avrpid checkout):
 *
 *     avrpid gen pid_config.toml -o pid_config.h
 *
 * Three files use avrpid, each beginning with the same three includes: this one (the API), the .c tab
 * (the implementation, compiled once) and the .S tab (the assembly kernel's pid_step()).
 *
 * setup() runs the controller against a simulated first-order plant: a setpoint step up, then down,
 * STEPS samples in all, keeping every input and output in RAM for a debugger or a simulator to read;
 * step_busy drops to 0 when they are complete. loop() then runs the real loop once every sample period:
 * setpoint from A0, measurement from A1, output to the PWM of pin 9.
 */
#include <avrpid_constants.h>
#include "pid_config.h"
#include <avrpid.h>

#define STEPS 80
#define SETPOINT_HIGH 600
#define SETPOINT_LOW 200

volatile int16_t step_setpoints[STEPS];
volatile int16_t step_measurements[STEPS];
volatile int16_t step_outputs[STEPS];
volatile uint8_t step_busy = 1;

static pid_state_t controller;
static const pid_params_t controller_params = PID_PARAMS_INIT;

void setup() {
  pid_init(&controller, &controller_params);
  int16_t measurement = 0;
  for (uint8_t n = 0; n < STEPS; n++) {
    const int16_t setpoint = n < STEPS / 2 ? SETPOINT_HIGH : SETPOINT_LOW;
    const int16_t output = pid_step(&controller, setpoint, measurement);
    step_setpoints[n] = setpoint;
    step_measurements[n] = measurement;
    step_outputs[n] = output;
    // The plant: a lag of 8 samples towards 4 measurement counts per output count.
    measurement = (int16_t)(measurement + (4 * output - measurement) / 8);
  }
  step_busy = 0;
  pid_init(&controller, &controller_params);  // the real loop starts afresh
}

void loop() {
  static unsigned long last_sample;
  const unsigned long now = micros();
  if (now - last_sample >= PID_SAMPLE_PERIOD_US) {
    last_sample += PID_SAMPLE_PERIOD_US;
    const int16_t setpoint = (int16_t)analogRead(A0);
    const int16_t measurement = (int16_t)analogRead(A1);
    analogWrite(9, pid_step(&controller, setpoint, measurement));
  }
}
