/*
 * Host batch simulation: the controller and the plant stepped in C, so a
 * sweep costs nanoseconds per sample instead of a Python round trip. The
 * arithmetic is done in the same order as avrpid.simulation, so the results
 * are identical to the last bit (IEEE doubles, no contraction in ISO C mode).
 */
#include <math.h>
#include <string.h>

#include "batch.h"

typedef char avrpid_batch_requires_matching_sizes[sizeof(((avrpid_plant_t *)0)->b) ==
                                                  AVRPID_BATCH_MAX_STATES * sizeof(double) ? 1 : -1];

static double plant_output(const avrpid_plant_t *plant, const double *state)
{
    double sum = 0.0;
    int i;

    for (i = 0; i < plant->states; i++) {
        sum += plant->c[i] * state[i];
    }
    return sum;
}

static int16_t measurement_of(const avrpid_plant_t *plant, double output)
{
    /* nearbyint rounds half to even in the default mode, like Python's round(). */
    double rounded = nearbyint(output);

    if (rounded < plant->measurement_min) {
        return plant->measurement_min;
    }
    if (rounded > plant->measurement_max) {
        return plant->measurement_max;
    }
    return (int16_t)rounded;
}

int avrpid_batch_run(pid_state_t *state, const avrpid_plant_t *plant, const int16_t *setpoints,
                     const double *load, size_t count, double *outputs, int16_t *controls)
{
    return avrpid_batch_run_changing(state, plant, setpoints, load, count, NULL, 0, outputs, controls);
}

int avrpid_batch_run_changing(pid_state_t *state, const avrpid_plant_t *plant, const int16_t *setpoints,
                              const double *load, size_t count, const pid_params_t *change, size_t change_at,
                              double *outputs, int16_t *controls)
{
    double x[AVRPID_BATCH_MAX_STATES] = {0.0};
    double pipeline[AVRPID_BATCH_MAX_DEAD_TIME];
    int head = 0;
    size_t n;

    if (plant->states < 1 || plant->states > AVRPID_BATCH_MAX_STATES || plant->dead_time_samples < 0 ||
        plant->dead_time_samples >= AVRPID_BATCH_MAX_DEAD_TIME) {
        return -1;
    }
    memset(pipeline, 0, sizeof pipeline);
    for (n = 0; n < count; n++) {
        double output = plant_output(plant, x);
        int16_t control;

        if (change != NULL && n == change_at) {
            (void)pid_set_params_l0(state, change);
        }
        control = pid_step_l0(state, setpoints[n], measurement_of(plant, output));
        double applied = (double)control + (load != NULL ? load[n] : 0.0);
        double next[AVRPID_BATCH_MAX_STATES];
        int i;
        int j;

        outputs[n] = output;
        controls[n] = control;
        if (plant->dead_time_samples > 0) {
            /* A ring of dead_time_samples inputs: take the oldest, put the newest in its place. */
            double oldest = pipeline[head];

            pipeline[head] = applied;
            head = (head + 1) % plant->dead_time_samples;
            applied = oldest;
        }
        for (i = 0; i < plant->states; i++) {
            double sum = 0.0;

            for (j = 0; j < plant->states; j++) {
                sum += plant->a[i][j] * x[j];
            }
            next[i] = sum + plant->b[i] * applied;
        }
        memcpy(x, next, sizeof x);
    }
    return 0;
}
