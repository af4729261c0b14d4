/* Interface of simavr_driver.c, shared with the cffi cdef in simavr.py. */
#ifndef AVRPID_SIMAVR_DRIVER_H
#define AVRPID_SIMAVR_DRIVER_H

#include <stdint.h>

#include <simavr/sim_avr.h>

enum { AVRPID_SIM_OK = 0, AVRPID_SIM_STOPPED = 1, AVRPID_SIM_TIMEOUT = 2 };

typedef struct {
    uint64_t calls;
    uint64_t total;
    uint64_t min;
    uint64_t max;
} avrpid_call_cycles_t;

/* Times every call of the function at address: first instruction through ret. */
typedef struct {
    uint32_t address;
    int inside;
    avr_cycle_count_t entry_cycle;
    uint16_t entry_stack;
    avrpid_call_cycles_t cycles;
} avrpid_call_timer_t;

/* Processor-in-the-loop: the demo firmware's ADC and PWM, seen as events. */
enum {
    AVRPID_PIL_UNTIL = 0,      /* the requested cycle was reached */
    AVRPID_PIL_ADC_START = 1,  /* a conversion started: answer with avrpid_pil_set_adc before running on */
    AVRPID_PIL_PWM_WRITE = 2,  /* OCR1A was written: pwm_value holds the new duty */
    AVRPID_PIL_STOPPED = 3     /* the core stopped or crashed */
};

typedef struct {
    avr_t *avr;
    int event;
    uint8_t adc_channel;          /* channel of the last conversion start */
    uint16_t pwm_value;           /* OCR1A after the last write */
    avr_cycle_count_t sleeping;   /* cycles the core spent asleep, in total (wake-up latency included) */
    avrpid_call_timer_t step;     /* pid_step's calls */
    avr_irq_t *adc[8];
    uint16_t uart_length;         /* characters USART0 sent, kept up to the buffer's size */
    char uart[1024];
} avrpid_pil_t;

/* Attach to a loaded ATmega328P: ADC reference AVCC at avcc_millivolts, no real-time sleeping, USART0's
 * output into uart (not the console). */
void avrpid_pil_attach(avrpid_pil_t *pil, avr_t *avr, uint32_t step_address, uint32_t avcc_millivolts);

/* Run until an event or until the cycle counter reaches until; returns the AVRPID_PIL_* event. */
int avrpid_pil_run(avrpid_pil_t *pil, avr_cycle_count_t until);

/* Drive ADC input channel with millivolts (the firmware reads millivolts·1023/avcc). */
void avrpid_pil_set_adc(avrpid_pil_t *pil, uint8_t channel, uint32_t millivolts);

/* Load an ELF onto a new core of type mcu; NULL if the file or the MCU is unknown. */
avr_t *avrpid_sim_load(const char *elf_path, const char *mcu, uint32_t frequency);

/* Run until the program counter reaches address (a flash byte address). */
int avrpid_sim_run_to(avr_t *avr, uint32_t address, uint64_t cycle_budget);

/*
 * Which instructions of the flash bytes [start, end) ran, where each went next and in how many
 * cycles: for the instruction at start + 2k, first[k] is the first successor address seen and
 * second[k] a different one seen later (0: none yet; no code of interest starts at address 0),
 * first_cycles[k] and second_cycles[k] the cycles the instruction took on the way there.
 */
typedef struct {
    uint32_t start;
    uint32_t end;
    uint32_t *first;
    uint32_t *second;
    uint8_t *first_cycles;
    uint8_t *second_cycles;
} avrpid_successor_log_t;

/* Run until data[flag_address] is 0, timing each call of the function at function_address
 * (first instruction through ret) and, unless log is NULL, logging successors.
 * Returns AVRPID_SIM_OK, or why it stopped early. */
int avrpid_sim_run_until_clear(avr_t *avr, uint16_t flag_address, uint32_t function_address,
                               uint64_t cycle_budget, avrpid_call_cycles_t *cycles,
                               avrpid_successor_log_t *log);

#endif
