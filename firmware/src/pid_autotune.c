/*
 * pid_autotune.c: the relay autotuner of pid_autotune.h. Its specification is avrpid.autotune, which it
 * matches sample for sample; the comments there say what each step decides, these say why the C is so.
 */
#include "pid_autotune.h"

#include <string.h>

#include "pid_exact.h"

/* Stages kept out of line where GCC would copy them into each caller: the copies cost AVR more flash. */
#if defined(__GNUC__)
#define AUTOTUNE_OUT_OF_LINE __attribute__((noinline))
#else
#define AUTOTUNE_OUT_OF_LINE
#endif

/* pid_autotune_t::phase. */
#define PHASE_HIGH 0x01      /* the relay outputs bias + d */
#define PHASE_BEGUN 0x02     /* the first cycle has begun: the sums count */

/* π as 355/113, and the fractional bits of the square root in Ku's denominator. */
#define PI_NUMERATOR 355u
#define PI_DENOMINATOR 113u
#define ROOT_SCALE 16u

static uint8_t stop(pid_autotune_t *tuner, uint8_t reason)
{
    tuner->status = reason;
    return reason;
}

/* What a step outputs once the tune has ended: the relay's centre when done, else the safe output. */
static int16_t ended_output(const pid_autotune_t *tuner)
{
    return (tuner->status == PID_AUTOTUNE_DONE) ? tuner->bias : tuner->config->safe_output;
}

uint8_t pid_autotune_start(pid_autotune_t *tuner, const pid_autotune_config_t *config, int16_t measurement)
{
    int32_t width = (int32_t)config->band_max - config->band_min;
    int32_t directed;

    memset(tuner, 0, sizeof *tuner);
    tuner->config = config;
    tuner->bias = config->bias;
    /* Each check keeps a later sum or difference within its type; see pid_autotune.h. */
    if (config->sample_period_us == 0u || config->sample_period_us > 1000000000uL || config->hysteresis < 0 ||
        config->amplitude <= 0 || config->response_counts <= 0 || config->band_min == INT16_MIN || width < 0 ||
        config->setpoint < config->band_min || config->setpoint > config->band_max ||
        config->half_cycle_timeout == 0u || config->half_cycle_timeout > PID_AUTOTUNE_HALF_CYCLE_MAX ||
        config->response_timeout == 0u || config->response_timeout > config->half_cycle_timeout ||
        config->agree_cycles < 2u || config->agree_cycles > PID_AUTOTUNE_AGREE_CYCLES_MAX ||
        config->max_cycles < config->agree_cycles || config->tolerance == 0u ||
        (int32_t)config->bias - config->amplitude < config->output_min ||
        (int32_t)config->bias + config->amplitude > config->output_max) {
        return stop(tuner, PID_AUTOTUNE_ABORT_CONFIG);
    }
    if (measurement < config->band_min || measurement > config->band_max) {
        return stop(tuner, PID_AUTOTUNE_ABORT_BAND);
    }
    directed = (config->options & PID_AUTOTUNE_REVERSE) ? -(int32_t)measurement : measurement;
    if (directed <= ((config->options & PID_AUTOTUNE_REVERSE) ? -(int32_t)config->setpoint : config->setpoint)) {
        tuner->phase = PHASE_HIGH;
    }
    tuner->lowest = (int16_t)directed;
    tuner->highest = (int16_t)directed;
    tuner->mark = (int16_t)directed;
    return PID_AUTOTUNE_RUNNING;
}

uint8_t pid_autotune_status(const pid_autotune_t *tuner)
{
    return tuner->status;
}

static uint32_t distance(uint32_t a, uint32_t b)
{
    return (a > b) ? a - b : b - a;
}

/* The sums start again: no cycle in them. */
static void start_run(pid_autotune_t *tuner)
{
    tuner->period_sum = 0u;
    tuner->swing_sum = 0u;
    tuner->agreeing = 0u;
}

/* Whether a cycle agrees with the mean of the k cycles in the sums: |value·k − sum|·256 <= tolerance·sum. */
AUTOTUNE_OUT_OF_LINE static int agrees(uint32_t value, uint32_t sum, uint8_t k, uint8_t tolerance)
{
    return distance(value * k, sum) * 256u <= (uint32_t)tolerance * sum;
}

/* The bias that makes the halves equal, by Marlin's rule, within [output_min + d, output_max − d]. */
static int16_t balanced_bias(const pid_autotune_t *tuner, uint16_t low_samples, uint32_t period)
{
    const pid_autotune_config_t *config = tuner->config;
    /* |d·(high − low)| < 2^15·2^16: int32. C's division truncates, as the model's does. */
    /* A cycle has a sample in each half, so period >= 2; the test says so for an analyser. */
    int32_t bias = tuner->bias + (int32_t)config->amplitude * ((int32_t)tuner->high_samples - low_samples) /
                                 (int32_t)(period != 0u ? period : 1u);
    int32_t lowest_bias = (int32_t)config->output_min + config->amplitude;
    int32_t highest_bias = (int32_t)config->output_max - config->amplitude;

    return (int16_t)((bias < lowest_bias) ? lowest_bias : (bias > highest_bias) ? highest_bias : bias);
}

/*
 * A cycle ended at a switch to high: it joins the run of cycles that agree, or starts a new one; then,
 * unless the tune has ended, the bias moves (starting a new run, which must be at one bias throughout).
 */
AUTOTUNE_OUT_OF_LINE static void end_cycle(pid_autotune_t *tuner, uint16_t low_samples)
{
    const pid_autotune_config_t *config = tuner->config;
    uint32_t period = (uint32_t)tuner->high_samples + low_samples;
    uint32_t swing = (uint32_t)((int32_t)tuner->highest - tuner->lowest);

    tuner->cycles++;
    if (tuner->agreeing == 0u || !agrees(period, tuner->period_sum, tuner->agreeing, config->tolerance) ||
        !agrees(swing, tuner->swing_sum, tuner->agreeing, config->tolerance)) {
        start_run(tuner);
    }
    tuner->period_sum += period;
    tuner->swing_sum += swing;
    tuner->agreeing++;
    if (tuner->agreeing >= config->agree_cycles) {
        (void)stop(tuner, PID_AUTOTUNE_DONE);
    } else if (tuner->cycles >= config->max_cycles) {
        (void)stop(tuner, PID_AUTOTUNE_ABORT_UNSETTLED);
    } else if (!(config->options & PID_AUTOTUNE_FIXED_BIAS) &&
               !agrees(2u * (uint32_t)tuner->high_samples, period, 1u, config->tolerance)) {
        /* The bias moves while the halves differ by more than the tolerance, then holds: a steady relay. */
        int16_t bias = balanced_bias(tuner, low_samples, period);

        if (bias != tuner->bias) {
            tuner->bias = bias;
            start_run(tuner);
        }
    }
}

int16_t pid_autotune_step(pid_autotune_t *tuner, int16_t measurement)
{
    const pid_autotune_config_t *config = tuner->config;
    int reverse = (config->options & PID_AUTOTUNE_REVERSE) != 0;
    int16_t directed;
    int32_t setpoint;
    int32_t progress;

    /* A running tune has band_min > INT16_MIN, so INT16_MIN is outside the band: said, for an analyser. */
    if (tuner->status == PID_AUTOTUNE_RUNNING &&
        (measurement < config->band_min || measurement > config->band_max || measurement == INT16_MIN)) {
        (void)stop(tuner, PID_AUTOTUNE_ABORT_BAND);
    }
    if (tuner->status != PID_AUTOTUNE_RUNNING) {
        return ended_output(tuner);
    }
    /* Within the band, band_min > INT16_MIN: the negation fits. */
    directed = reverse ? (int16_t)-measurement : measurement;
    setpoint = reverse ? -(int32_t)config->setpoint : config->setpoint;
    if (tuner->phase & PHASE_HIGH) {
        if (directed > setpoint + config->hysteresis) {
            tuner->high_samples = tuner->half_samples;
            tuner->half_samples = 0u;
            tuner->highest = directed;
            tuner->mark = directed;
            tuner->stalled = 0u;
            tuner->phase &= PHASE_BEGUN;
        }
    } else if (directed < setpoint - config->hysteresis) {
        if (tuner->phase & PHASE_BEGUN) {
            end_cycle(tuner, tuner->half_samples);
            if (tuner->status != PID_AUTOTUNE_RUNNING) {
                return ended_output(tuner);
            }
        }
        tuner->half_samples = 0u;
        tuner->lowest = directed;
        tuner->mark = directed;
        tuner->stalled = 0u;
        tuner->phase = PHASE_HIGH | PHASE_BEGUN;
    }
    if (++tuner->half_samples > config->half_cycle_timeout) {
        (void)stop(tuner, PID_AUTOTUNE_ABORT_TIMEOUT);
        return config->safe_output;
    }
    /*
     * Progress is a move of response_counts towards the relay's push from the mark, which follows the
     * measurement while it moves the other way; every sample without progress counts as stalled.
     */
    if (tuner->phase & PHASE_HIGH) {
        if (directed < tuner->lowest) {
            tuner->lowest = directed;
        }
        progress = (int32_t)directed - tuner->mark;
    } else {
        if (directed > tuner->highest) {
            tuner->highest = directed;
        }
        progress = (int32_t)tuner->mark - directed;
    }
    if (progress >= config->response_counts) {
        tuner->mark = directed;
        tuner->stalled = 0u;
    } else {
        if (progress < 0) {
            tuner->mark = directed;
        }
        if (++tuner->stalled > config->response_timeout) {
            (void)stop(tuner, PID_AUTOTUNE_ABORT_NO_RESPONSE);
            return config->safe_output;
        }
    }
    /* Within the output limits: pid_autotune_start() and balanced_bias() keep bias ± d there. */
    return (int16_t)((tuner->phase & PHASE_HIGH) ? (int32_t)tuner->bias + config->amplitude
                                                  : (int32_t)tuner->bias - config->amplitude);
}

/* value = a·b, exactly. */
static void exact_product(pid_exact_t *value, uint32_t a, uint32_t b)
{
    uint8_t index;

    memset(value, 0, sizeof *value);
    for (index = 0u; index < 4u; index++) {
        value->byte[index] = (uint8_t)(a >> (8u * index));
    }
    pid_exact_multiply(value, b);
}

/* first >= second. */
static uint8_t at_least(const pid_exact_t *first, const pid_exact_t *second)
{
    uint8_t index = PID_EXACT_BYTES;

    while (index > 0u) {
        index--;
        if (first->byte[index] != second->byte[index]) {
            return first->byte[index] > second->byte[index];
        }
    }
    return 1u;
}

/*
 * ⌊√value⌋ for value < 2^64, a bit at a time (32 rounds of an add, a compare and two shifts), on the
 * exact integers; value is consumed.
 */
static uint32_t square_root(pid_exact_t *value)
{
    pid_exact_t root;
    pid_exact_t bit;
    pid_exact_t trial;
    uint32_t result = 0u;
    uint8_t round;

    exact_product(&root, 0u, 0u);
    exact_product(&bit, 1u, 1u);
    pid_exact_shift_left(&bit, 62u);
    for (round = 0u; round < 32u; round++) {
        trial = root;
        pid_exact_add(&trial, &bit, 0u);
        pid_exact_shift_right(&root, 1u);
        result <<= 1;
        if (at_least(value, &trial)) {
            pid_exact_add(value, &trial, 1u);
            pid_exact_add(&root, &bit, 0u);
            result |= 1u;
        }
        pid_exact_shift_right(&bit, 2u);
    }
    return result;
}

uint8_t pid_autotune_result(const pid_autotune_t *tuner, pid_autotune_result_t *result)
{
    uint32_t hysteresis_sum;
    pid_exact_t difference;
    pid_exact_t hysteresis_square;

    if (tuner->status != PID_AUTOTUNE_DONE) {
        return tuner->status;
    }
    /* 2nH: the hysteresis band of each cycle's swing, summed. */
    hysteresis_sum = 2u * tuner->agreeing * (uint32_t)tuner->config->hysteresis;
    if (tuner->swing_sum <= hysteresis_sum) {
        /* Cannot happen: a cycle's swing is at least 2H + 2. The check keeps the root's argument positive. */
        return PID_AUTOTUNE_ABORT_CONFIG;
    }
    /* (S² − (2nH)²)·16², S < 2^19: below 2^46. */
    exact_product(&difference, tuner->swing_sum * ROOT_SCALE, tuner->swing_sum * ROOT_SCALE);
    exact_product(&hysteresis_square, hysteresis_sum * ROOT_SCALE, hysteresis_sum * ROOT_SCALE);
    pid_exact_add(&difference, &hysteresis_square, 1u);
    result->ku_numerator = (uint32_t)ROOT_SCALE * 8u * PI_DENOMINATOR * tuner->agreeing *
                           (uint32_t)tuner->config->amplitude;
    result->ku_denominator = PI_NUMERATOR * square_root(&difference);
    result->period_sum = tuner->period_sum;
    result->swing_sum = tuner->swing_sum;
    result->cycles = tuner->agreeing;
    return PID_AUTOTUNE_DONE;
}

/*
 * The float nearest a·b / (c·d), ties to even, for a·b < 2^62 and 0 < c·d < 2^62: the divisor is brought
 * within a factor of two of the dividend (so the quotient's exponent is within ±62, a normal float), then
 * 24 quotient bits and the remainder decide.
 */
static float nearest_float(uint32_t a, uint32_t b, uint32_t c, uint32_t d)
{
    pid_exact_t numerator;
    pid_exact_t denominator;
    int16_t numerator_bits;
    int16_t exponent;
    uint32_t mantissa = 0u;
    uint32_t bits;
    uint8_t round;
    float value;

    exact_product(&numerator, a, b);
    exact_product(&denominator, c, d);
    numerator_bits = (int16_t)pid_exact_bits(&numerator);
    if (numerator_bits == 0) {
        return 0.0f;
    }
    exponent = (int16_t)(numerator_bits - (int16_t)pid_exact_bits(&denominator));
    if (exponent > 0) {
        pid_exact_shift_left(&denominator, (uint16_t)exponent);
    } else {
        pid_exact_shift_left(&numerator, (uint16_t)-exponent);
    }
    if (!at_least(&numerator, &denominator)) {
        pid_exact_shift_left(&numerator, 1u);
        exponent--;
    }
    for (round = 0u; round < 24u; round++) {
        mantissa <<= 1;
        if (at_least(&numerator, &denominator)) {
            pid_exact_add(&numerator, &denominator, 1u);
            mantissa |= 1u;
        }
        pid_exact_shift_left(&numerator, 1u);
    }
    /* The remainder, doubled, against the divisor: above half, or half with an odd mantissa, rounds up. */
    if (at_least(&numerator, &denominator) &&
        (mantissa & 1u || !at_least(&denominator, &numerator))) {
        mantissa++;
        if (mantissa >> 24) {
            mantissa >>= 1;
            exponent++;
        }
    }
    /* |exponent| <= 62 by the bounds above; the test says so for an analyser (and would give 0). */
    if (exponent < -126 || exponent > 127) {
        return 0.0f;
    }
    bits = ((uint32_t)(exponent + 127) << 23) | (mantissa & 0x7FFFFFu);
    memcpy(&value, &bits, sizeof value);
    return value;
}

uint8_t pid_autotune_gains(const pid_autotune_t *tuner, uint64_t rule, pid_gains_t *gains)
{
    pid_autotune_result_t result;
    uint8_t status = pid_autotune_result(tuner, &result);
    uint32_t period_us = tuner->config->sample_period_us;
    uint32_t per_second;
    /* The rule's six ratio bytes: Kp's numerator and denominator, then Ti's, then Td's. */
    uint8_t ratio[6];
    uint8_t index;

    if (status != PID_AUTOTUNE_DONE) {
        return status;
    }
    for (index = 0u; index < sizeof ratio; index++) {
        ratio[index] = (uint8_t)rule;
        rule >>= 8;
    }
    if (ratio[0] == 0u || ratio[1] == 0u || ratio[3] == 0u || ratio[5] == 0u) {
        return PID_AUTOTUNE_ABORT_CONFIG;
    }
    per_second = (uint32_t)result.cycles * 1000000u;
    /* Pu·T·ratio: P < 2^20 samples times a byte, T <= 10^9 µs < 2^30; Ku's denominator times a byte
     * below 2^40, the others below 2^31. */
    gains->kp = nearest_float(result.ku_numerator, ratio[0], result.ku_denominator, ratio[1]);
    gains->ti = nearest_float(result.period_sum * ratio[2], period_us, per_second, ratio[3]);
    gains->td = nearest_float(result.period_sum * ratio[4], period_us, per_second, ratio[5]);
    gains->sample_period = nearest_float(period_us, 1u, 1000000u, 1u);
    return PID_AUTOTUNE_DONE;
}

/* The report writes its text a character at a time, from immediates: AVR keeps string constants in RAM. */
static uint8_t put(char *line, uint8_t length, char character)
{
    if (length < PID_AUTOTUNE_REPORT_MAX) {
        line[length++] = character;
    }
    return length;
}

static uint8_t put_number(char *line, uint8_t length, uint32_t magnitude)
{
    char digits[10];
    uint8_t count = 0u;

    memset(digits, 0, sizeof digits);
    do {
        digits[count++] = (char)('0' + magnitude % 10u);
        magnitude /= 10u;
    } while (magnitude != 0u && count < sizeof digits);
    while (count != 0u) {
        length = put(line, length, digits[--count]);
    }
    return length;
}

/* " key=value", the value negative where negative is set. */
static uint8_t put_field(char *line, uint8_t length, char key, uint32_t magnitude, uint8_t negative)
{
    length = put(line, length, ' ');
    length = put(line, length, key);
    length = put(line, length, '=');
    if (negative) {
        length = put(line, length, '-');
    }
    return put_number(line, length, magnitude);
}

static uint8_t put_signed(char *line, uint8_t length, char key, int16_t value)
{
    return put_field(line, length, key, (uint32_t)((value < 0) ? -(int32_t)value : value), value < 0);
}

/* " key=sum/count". */
static uint8_t put_ratio(char *line, uint8_t length, char key, uint32_t sum, uint32_t count)
{
    length = put_field(line, length, key, sum, 0u);
    length = put(line, length, '/');
    return put_number(line, length, count);
}

uint8_t pid_autotune_report(const pid_autotune_t *tuner, char *line)
{
    const pid_autotune_config_t *config = tuner->config;
    pid_autotune_result_t result;
    uint8_t length = put(line, 0u, 'A');

    length = put(line, length, 'T');
    length = put(line, length, '1');
    length = put_field(line, length, 's', tuner->status, 0u);
    length = put_field(line, length, 'c', tuner->cycles, 0u);
    length = put_ratio(line, length, 'p', tuner->period_sum, tuner->agreeing);
    length = put_ratio(line, length, 'w', tuner->swing_sum, tuner->agreeing);
    if (pid_autotune_result(tuner, &result) == PID_AUTOTUNE_DONE) {
        length = put_ratio(line, length, 'k', result.ku_numerator, result.ku_denominator);
    }
    length = put_signed(line, length, 'b', tuner->bias);
    length = put_signed(line, length, 'd', config->amplitude);
    length = put_signed(line, length, 'y', config->hysteresis);
    length = put_signed(line, length, 'r', config->setpoint);
    length = put_field(line, length, 'o', config->options, 0u);
    length = put_field(line, length, 't', config->sample_period_us, 0u);
    line[length] = '\0';
    return length;
}
