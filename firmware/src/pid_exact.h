/*
 * pid_exact.h: pid_gains.c's exact unsigned integers, which pid_autotune.c shares: with them it states Ku
 * and rounds ratios to floats exactly, with no 64-bit arithmetic to link and no code of its own for it.
 * Internal to the library.
 */
#ifndef AVRPID_PID_EXACT_H
#define AVRPID_PID_EXACT_H

#include <stdint.h>

/* 224 bits: the largest product formed is Kp·(1 − b)·input, 24 + 150 + 16 bits for the smallest b. */
#define PID_EXACT_BYTES 28
#define PID_EXACT_BITS (8 * PID_EXACT_BYTES)

/* Unsigned integers of PID_EXACT_BITS, least significant byte first: bytes keep AVR's code short. */
typedef struct {
    uint8_t byte[PID_EXACT_BYTES];
} pid_exact_t;

/* The bit length, 0..PID_EXACT_BITS. */
uint16_t pid_exact_bits(const pid_exact_t *value);
/* value·2^count; the callers keep the result within PID_EXACT_BITS. */
void pid_exact_shift_left(pid_exact_t *value, uint16_t count);
/* floor(value / 2^count); 1 where bits set were shifted out. */
uint8_t pid_exact_shift_right(pid_exact_t *value, uint16_t count);
/* sum += addend, or with subtract, sum −= addend where sum >= addend. */
void pid_exact_add(pid_exact_t *sum, const pid_exact_t *addend, uint8_t subtract);
/* value·factor; the callers keep it within PID_EXACT_BITS. */
void pid_exact_multiply(pid_exact_t *value, uint32_t factor);

#endif /* AVRPID_PID_EXACT_H */
