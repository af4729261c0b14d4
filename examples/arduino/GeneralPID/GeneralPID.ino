/*
 * GeneralPID: avrpid's general controller, with the gains set in setup(). Nothing to generate and no
 * extra tabs: install the library and include <avrpid.h>.
 *
 * setup() computes the parameters from the physical gains on the board (exactly as `avrpid gen` would
 * quantise them), then runs the controller against a simulated first-order plant: a setpoint step up,
 * then down, STEPS samples in all, keeping every input and output in RAM for a debugger or a simulator
 * to read; step_busy drops to 0 when they are complete. A quarter of the way in it divides Kp by ten on
 * the running loop, without a bump, and the scaling changes with it. loop() then runs the real loop with
 * the first gains once every sample period: setpoint from A0, measurement from A1, output to the PWM of
 * pin 9. Gains the controller cannot take leave the output at 0, and step_status says which field.
 */
#include <avrpid.h>

#define STEPS 80
#define SETPOINT_HIGH 600
#define SETPOINT_LOW 200
#define SAMPLE_PERIOD_US 10000UL

volatile int16_t step_setpoints[STEPS];
volatile int16_t step_measurements[STEPS];
volatile int16_t step_outputs[STEPS];
volatile int8_t step_status[3];
volatile uint8_t step_busy = 1;

static pid_state_t controller;
static pid_params_t params;
static pid_gains_t gains;  // zero: every field's default but b, set below
static bool ready;         // the real loop has gains it took
static unsigned long last_sample;

void setup() {
  gains.kp = 0.5f;
  gains.ti = 0.08f;
  gains.td = 0.01f;
  gains.n = 10.0f;  // this feature set filters D: N must be given (a large N is nearly no filter)
  gains.b = 1.0f;   // proportional on error (0 would be on measurement)
  gains.c = 0.0f;
  gains.sample_period = 0.01f;
  gains.output_min = 0;
  gains.output_max = 255;
  step_status[0] = pid_params_from_gains(&params, &gains);
  if (step_status[0] == PID_OK) {
    pid_init(&controller, &params);
    int16_t measurement = 0;
    for (uint8_t n = 0; n < STEPS; n++) {
      if (n == STEPS / 4) {
        gains.kp = 0.05f;  // a tenth of the gain, on the running loop: bumpless
        step_status[1] = pid_params_from_gains(&params, &gains);
        if (step_status[1] == PID_OK) {
          pid_set_params(&controller, &params);
        }
      }
      const int16_t setpoint = n < STEPS / 2 ? SETPOINT_HIGH : SETPOINT_LOW;
      const int16_t output = pid_step(&controller, setpoint, measurement);
      step_setpoints[n] = setpoint;
      step_measurements[n] = measurement;
      step_outputs[n] = output;
      // The plant: a lag of 8 samples towards 4 measurement counts per output count.
      measurement = (int16_t)(measurement + (4 * output - measurement) / 8);
    }
    gains.kp = 0.5f;  // the real loop starts afresh, with the first gains
    step_status[2] = pid_params_from_gains(&params, &gains);
    if (step_status[2] == PID_OK) {
      pid_init(&controller, &params);
      ready = true;
    }
  }
  step_busy = 0;
  analogWrite(9, 0);
  last_sample = micros();  // setup() took a while: the first period starts now
}

void loop() {
  const unsigned long now = micros();
  if (ready && now - last_sample >= SAMPLE_PERIOD_US) {
    last_sample += SAMPLE_PERIOD_US;
    const int16_t setpoint = (int16_t)analogRead(A0);
    const int16_t measurement = (int16_t)analogRead(A1);
    analogWrite(9, pid_step(&controller, setpoint, measurement));
  }
}
