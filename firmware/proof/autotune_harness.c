/*
 * autotune_harness.c: the entry point of Frama-C's Eva over pid_autotune.c (invoke prove). Each value
 * drawn below stands for every value of its type, so what Eva proves of this program holds for every
 * input: an experiment of any bits, started at any measurement, then any sequence of steps with any
 * readings, with the status, the result, the gains by a rule of any bits and the report line asked for
 * at any point, any number of times.
 */
#include "__fc_builtin.h"
#include "pid_autotune.h"

static void any_bytes(void *object, size_t size)
{
    Frama_C_make_unknown((char *)object, size);
}

static int16_t any_int16(void)
{
    return Frama_C_short_interval(INT16_MIN, INT16_MAX);
}

int main(void)
{
    pid_autotune_config_t config;
    pid_autotune_t tuner;
    pid_autotune_result_t result;
    pid_gains_t gains;
    uint64_t rule;
    char line[PID_AUTOTUNE_REPORT_MAX + 1];

    any_bytes(&config, sizeof config);
    (void)pid_autotune_start(&tuner, &config, any_int16());
    while (Frama_C_nondet(0, 1)) {
        switch (Frama_C_interval(0, 4)) {
        case 0:
            (void)pid_autotune_status(&tuner);
            break;
        case 1:
            (void)pid_autotune_result(&tuner, &result);
            break;
        case 2:
            any_bytes(&gains, sizeof gains);
            any_bytes(&rule, sizeof rule);
            (void)pid_autotune_gains(&tuner, rule, &gains);
            break;
        case 3:
            (void)pid_autotune_report(&tuner, line);
            break;
        default:
            (void)pid_autotune_step(&tuner, any_int16());
            break;
        }
    }
    return 0;
}
