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

/* Load an ELF onto a new core of type mcu; NULL if the file or the MCU is unknown. */
avr_t *avrpid_sim_load(const char *elf_path, const char *mcu, uint32_t frequency);

/* Run until the program counter reaches address (a flash byte address). */
int avrpid_sim_run_to(avr_t *avr, uint32_t address, uint64_t cycle_budget);

/* Run until data[flag_address] is 0, timing each call of the function at function_address
 * (first instruction through ret). Returns AVRPID_SIM_OK, or why it stopped early. */
int avrpid_sim_run_until_clear(avr_t *avr, uint16_t flag_address, uint32_t function_address,
                               uint64_t cycle_budget, avrpid_call_cycles_t *cycles);

#endif
