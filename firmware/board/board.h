/**
 * @file board.h
 * @brief The demo firmwares' ATmega328P board: Timer0 paces the samples, the ADC reads the inputs, the
 *        10-bit PWM on OC1A (PB1) is the output, and USART0 sends text.
 *
 * Timer0 (CTC) raises a sample flag every T, from the PID_DEMO_TIMER0_* timing the build passes
 * (invoke build, the processor-in-the-loop). board_wait_for_sample() sleeps until it is due.
 */
#ifndef AVRPID_BOARD_H
#define AVRPID_BOARD_H

#include <stdint.h>

enum { BOARD_ADC_SETPOINT = 0, BOARD_ADC_MEASUREMENT = 1, BOARD_ADC_INNER_MEASUREMENT = 2 };

/* Samples that came due while an earlier one was still waiting: each is a missed deadline. */
extern volatile uint16_t pid_demo_overruns;

/** Timer, PWM (at initial_output) and ADC, then interrupts on. */
void board_init(uint16_t initial_output);

/** USART0 as a transmitter, 9600 baud, 8N1. */
void board_uart_init(void);

/** Sleep (idle: Timer0 runs) until the next sample is due. */
void board_wait_for_sample(void);

/** One conversion of ADC channel (0..7), AVcc reference. */
int16_t board_adc_read(uint8_t channel);

/** The PWM duty, 0..1023. */
void board_write_output(int16_t output);

/** Send one character if USART0 can take it now; 1 if it was sent, 0 if busy. */
uint8_t board_uart_try_put(char character);

#endif /* AVRPID_BOARD_H */
