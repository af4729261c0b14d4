/**
 * @file pid_autotune.h
 * @brief avrpid's relay autotuner: the firmware finds its own ultimate gain and period, safely, and turns
 *        them into gains by a tuning rule.
 *
 * Called once per sample in place of the controller's step, it drives the output as a relay,
 * bias ± amplitude, switching when the measurement crosses the setpoint by more than the hysteresis
 * (Åström & Hägglund's relay experiment, AVR221 §2.4's ultimate point without raising Kp by hand).
 * A cycle runs from one switch to high to the next; the first switch to high begins the first. Each
 * cycle's period (samples) and swing (the measurement's peak to peak, counts) are measured, and the tune
 * is done when `agree_cycles` cycles in a row agree with their mean within `tolerance`/256. Unless
 * PID_AUTOTUNE_FIXED_BIAS is set, the bias moves after a cycle whose half-periods differ by more than the
 * tolerance (Marlin's M303 rule), and a new bias starts a new run of cycles.
 *
 * Safety: it aborts into `safe_output`, on the sample of the cause, when the measurement leaves
 * [band_min, band_max], when a half-cycle lasts more than `half_cycle_timeout` samples, when the
 * measurement has made no progress of `response_counts` towards the relay's push for more than
 * `response_timeout` samples (a stuck sensor, an open heater; while it still moves the other way after a
 * switch, that counts as no progress), or when `max_cycles` cycles pass without agreement.
 * pid_autotune_status() says which.
 *
 * The result is exact integers: Ku = 4d/(π·√(a² − H²)) with a = swing/2, as the rational
 * ku_numerator/ku_denominator, and Pu as period_sum/cycles samples. pid_autotune_gains() turns them
 * into Kp, Ti and Td by a rule, as floats for pid_params_from_gains(); pid_set_params() then takes them
 * bumplessly. Integer arithmetic only; the Python module `avrpid.autotune` is the executable
 * specification, which this code matches sample for sample and bit for bit.
 */
#ifndef AVRPID_PID_AUTOTUNE_H
#define AVRPID_PID_AUTOTUNE_H

#include <stdint.h>

#include "pid.h"

#ifdef __cplusplus
extern "C" {
#endif

/** pid_autotune_status(): running, done, or why it stopped. */
#define PID_AUTOTUNE_RUNNING 0
#define PID_AUTOTUNE_DONE 1
/** The measurement left [band_min, band_max]. */
#define PID_AUTOTUNE_ABORT_BAND 2
/** A half-cycle lasted more than half_cycle_timeout samples. */
#define PID_AUTOTUNE_ABORT_TIMEOUT 3
/** The measurement made no progress of response_counts towards the relay for response_timeout samples. */
#define PID_AUTOTUNE_ABORT_NO_RESPONSE 4
/** max_cycles cycles passed and the last agree_cycles did not agree. */
#define PID_AUTOTUNE_ABORT_UNSETTLED 5
/** pid_autotune_start() refused the configuration (see its checks). */
#define PID_AUTOTUNE_ABORT_CONFIG 6

/** pid_autotune_config_t::options. */
#define PID_AUTOTUNE_FIXED_BIAS 0x01 /**< The bias stays as configured: an asymmetric relay, for a FOPDT fit. */
#define PID_AUTOTUNE_REVERSE 0x02    /**< A higher output lowers the measurement (cooling). */

/**
 * A tuning rule for pid_autotune_gains(): its ratios Kp/Ku, Ti/Pu and Td/Pu as numerator and denominator
 * each (0..255, denominators 1..255; Ti's or Td's numerator 0 leaves out that action), packed into one integer
 * constant, so a rule costs no RAM. Any rule can be given this way; these are the usual ones.
 */
#define PID_AUTOTUNE_RULE(kp_num, kp_den, ti_num, ti_den, td_num, td_den)                                        \
    ((uint64_t)(kp_num) | (uint64_t)(kp_den) << 8 | (uint64_t)(ti_num) << 16 | (uint64_t)(ti_den) << 24 |        \
     (uint64_t)(td_num) << 32 | (uint64_t)(td_den) << 40)
/** AVR221 Table 2-1 (Ziegler–Nichols): P 0.5 Ku; PI 0.45 Ku, Ti 0.85 Pu; PD 0.65 Ku, Td 0.12 Pu; PID 0.65 Ku,
 *  0.5 Pu, 0.12 Pu. */
#define PID_AUTOTUNE_RULE_ZN_P PID_AUTOTUNE_RULE(1, 2, 0, 1, 0, 1)
#define PID_AUTOTUNE_RULE_ZN_PI PID_AUTOTUNE_RULE(9, 20, 17, 20, 0, 1)
#define PID_AUTOTUNE_RULE_ZN_PD PID_AUTOTUNE_RULE(13, 20, 0, 1, 3, 25)
#define PID_AUTOTUNE_RULE_ZN_PID PID_AUTOTUNE_RULE(13, 20, 1, 2, 3, 25)
/** Tyreus–Luyben, the conservative one: PI Ku/3.2, 2.2 Pu; PID Ku/2.2, 2.2 Pu, Pu/6.3. */
#define PID_AUTOTUNE_RULE_TL_PI PID_AUTOTUNE_RULE(5, 16, 11, 5, 0, 1)
#define PID_AUTOTUNE_RULE_TL_PID PID_AUTOTUNE_RULE(5, 11, 11, 5, 10, 63)

/** Bounds pid_autotune_start() checks, which keep every sum within its type. */
#define PID_AUTOTUNE_AGREE_CYCLES_MAX 8
#define PID_AUTOTUNE_HALF_CYCLE_MAX 32767u
/** The report line's longest length, without its terminating zero. */
#define PID_AUTOTUNE_REPORT_MAX 120

/** The experiment. Keep it alive while the tune runs: the state points to it. */
typedef struct {
    uint32_t sample_period_us;   /**< T in microseconds, 1..10^9: for Ti, Td and the report. */
    int16_t setpoint;            /**< The relay switches around it (measurement counts). */
    int16_t hysteresis;          /**< H >= 0: it switches when the measurement is beyond setpoint ± H. */
    int16_t bias;                /**< The relay's starting centre (output counts). */
    int16_t amplitude;           /**< d > 0: the relay outputs bias + d and bias − d. */
    int16_t output_min;          /**< The bias stays within [output_min + d, output_max − d]. */
    int16_t output_max;
    int16_t safe_output;         /**< The output after an abort. */
    int16_t band_min;            /**< The measurement must stay within [band_min, band_max]. */
    int16_t band_max;
    int16_t response_counts;     /**< > 0: the move that shows the plant responds. */
    uint16_t response_timeout;   /**< 1..half_cycle_timeout samples without progress: more than the dead
                                      time and the turn after a switch. */
    uint16_t half_cycle_timeout; /**< 1..PID_AUTOTUNE_HALF_CYCLE_MAX samples. */
    uint8_t agree_cycles;        /**< 2..PID_AUTOTUNE_AGREE_CYCLES_MAX cycles in a row that agree. */
    uint8_t max_cycles;          /**< agree_cycles..255 measured cycles at most. */
    uint8_t tolerance;           /**< 1..255: the agreement, in 1/256 of the mean. */
    uint8_t options;             /**< PID_AUTOTUNE_FIXED_BIAS, PID_AUTOTUNE_REVERSE. */
} pid_autotune_config_t;

/** The tuner's state (treat as opaque). */
typedef struct {
    const pid_autotune_config_t *config;
    uint32_t period_sum;    /**< Samples of the agreeing cycles. */
    uint32_t swing_sum;     /**< Their swings (counts). */
    int16_t bias;
    int16_t lowest;         /**< The lowest (directed) measurement of the high half. */
    int16_t highest;        /**< The highest of the low half. */
    int16_t mark;           /**< Where the measurement last made progress towards the relay's push. */
    uint16_t half_samples;  /**< Samples into the current half-cycle. */
    uint16_t stalled;       /**< Samples since the last progress. */
    uint16_t high_samples;  /**< The current cycle's high half. */
    uint8_t cycles;         /**< Cycles measured. */
    uint8_t agreeing;       /**< Cycles in the sums. */
    uint8_t status;         /**< PID_AUTOTUNE_RUNNING, _DONE or _ABORT_*. */
    uint8_t phase;          /**< High, first cycle begun (pid_autotune.c's PHASE_*). */
} pid_autotune_t;

/** The experiment's result: the integers that define Ku and Pu exactly. */
typedef struct {
    uint32_t ku_numerator;   /**< Ku = ku_numerator / ku_denominator (output counts per count). */
    uint32_t ku_denominator;
    uint32_t period_sum;     /**< Pu = period_sum / cycles samples. */
    uint32_t swing_sum;      /**< a = swing_sum / (2·cycles) counts. */
    uint8_t cycles;
} pid_autotune_result_t;

/**
 * Start a tune. The measurement is the plant's at rest; the relay starts high at or below the setpoint
 * (at or above it with PID_AUTOTUNE_REVERSE), low otherwise.
 *
 * @return PID_AUTOTUNE_RUNNING; PID_AUTOTUNE_ABORT_BAND for a measurement outside the band; or
 *         PID_AUTOTUNE_ABORT_CONFIG where a field is outside its range above,
 *         or bias ± d does not fit the output limits.
 *         After a refusal every step returns safe_output.
 */
uint8_t pid_autotune_start(pid_autotune_t *tuner, const pid_autotune_config_t *config, int16_t measurement);

/**
 * One sample of the tune: the output to apply now.
 *
 * **Scaling and overflow.** Counts only, in int32 where a difference of two int16 values is formed; the
 * sums are bounded by pid_autotune_start()'s checks (cycles of at most 2·PID_AUTOTUNE_HALF_CYCLE_MAX
 * samples, at most PID_AUTOTUNE_AGREE_CYCLES_MAX of them in the sums).
 */
int16_t pid_autotune_step(pid_autotune_t *tuner, int16_t measurement);

/** PID_AUTOTUNE_RUNNING, PID_AUTOTUNE_DONE or the PID_AUTOTUNE_ABORT_* that stopped it. */
uint8_t pid_autotune_status(const pid_autotune_t *tuner);

/**
 * Ku and Pu of a finished tune.
 *
 * **Scaling and overflow.** π is 355/113 (8.5·10^-8 relative) and the square root ⌊16·√(S² − (2nH)²)⌋
 * of the swing sum S over n cycles, whose floor costs less than 1/(16·√(S² − (2nH)²)) relative (1.5·10^-4
 * for a swing sum of 412): ku_numerator = 16·904·n·d and ku_denominator = 355·⌊16·√(…)⌋, both below 2^32.
 *
 * @return PID_AUTOTUNE_DONE with *result filled, else the status, and *result untouched.
 */
uint8_t pid_autotune_result(const pid_autotune_t *tuner, pid_autotune_result_t *result);

/**
 * Kp, Ti, Td and T of a finished tune by a rule (PID_AUTOTUNE_RULE), into *gains (its other fields are
 * left as they are, for pid_params_from_gains()): each is the float nearest the exact rational (ties to
 * even) of the rule's ratio times Ku or Pu, with T = sample_period_us/10^6.
 *
 * @return PID_AUTOTUNE_DONE with *gains changed, else the status (or PID_AUTOTUNE_ABORT_CONFIG for a
 *         rule with a zero denominator or no Kp), and *gains untouched.
 */
uint8_t pid_autotune_gains(const pid_autotune_t *tuner, uint64_t rule, pid_gains_t *gains);

/**
 * The tune as one line of text for a serial port (docs/autotune.md gives the format), with a
 * terminating zero and no newline.
 *
 * @param line At least PID_AUTOTUNE_REPORT_MAX + 1 bytes.
 * @return The line's length.
 */
uint8_t pid_autotune_report(const pid_autotune_t *tuner, char *line);

#ifdef __cplusplus
}
#endif

#endif /* AVRPID_PID_AUTOTUNE_H */
