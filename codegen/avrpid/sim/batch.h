/* Interface of batch.c, shared with the cffi cdef in batch.py. */
#ifndef AVRPID_BATCH_H
#define AVRPID_BATCH_H

#include <stddef.h>
#include <stdint.h>

#include "pid.h"

enum { AVRPID_BATCH_MAX_STATES = 8, AVRPID_BATCH_MAX_DEAD_TIME = 4096 };

/* A linear plant discretised at T (zero-order hold), as avrpid.simulation.LinearPlant holds it. The
 * array sizes are AVRPID_BATCH_MAX_STATES written out, for the cffi cdef; batch.c checks that they agree. */
typedef struct {
    int states;
    double a[8][8];
    double b[8];
    double c[8];
    int dead_time_samples;
    int16_t measurement_min;
    int16_t measurement_max;
} avrpid_plant_t;

/* Closed loop for count samples, exactly as avrpid.simulation.closed_loop with quantise on:
 * outputs[n] is y(n) before rounding, controls[n] the controller output. Returns 0, or -1
 * for a plant beyond the limits above. */
int avrpid_batch_run(pid_state_t *state, const avrpid_plant_t *plant, const int16_t *setpoints,
                     const double *load, size_t count, double *outputs, int16_t *controls);

/* The same, with pid_set_params(change) just before sample change_at (no change where change is NULL). */
int avrpid_batch_run_changing(pid_state_t *state, const avrpid_plant_t *plant, const int16_t *setpoints,
                              const double *load, size_t count, const pid_params_t *change, size_t change_at,
                              double *outputs, int16_t *controls);

#endif
