/*
 * C half of avrpid.simavr: loops that step libsimavr one instruction at a
 * time belong here, not in Python. Compiled by cffi (API mode).
 */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>

#include "simavr_driver.h"

/* simavr announces every section it loads; keep the reports readable and show only problems. */
static void log_problems_only(avr_t *avr, const int level, const char *format, va_list arguments)
{
    (void)avr;
    if (level <= LOG_WARNING) {
        vfprintf(stderr, format, arguments);
    }
}

avr_t *avrpid_sim_load(const char *elf_path, const char *mcu, uint32_t frequency)
{
    elf_firmware_t firmware;
    avr_t *avr;

    avr_global_logger_set(log_problems_only);
    memset(&firmware, 0, sizeof firmware);
    if (elf_read_firmware(elf_path, &firmware) != 0) {
        return NULL;
    }
    avr = avr_make_mcu_by_name(mcu);
    if (avr == NULL) {
        return NULL;
    }
    avr_init(avr);
    avr->frequency = frequency;
    avr_load_firmware(avr, &firmware);
    return avr;
}

int avrpid_sim_run_to(avr_t *avr, uint32_t address, uint64_t cycle_budget)
{
    avr_cycle_count_t deadline = avr->cycle + cycle_budget;

    while (avr->pc != address) {
        int state = avr_run(avr);

        if (state == cpu_Done || state == cpu_Crashed) {
            return AVRPID_SIM_STOPPED;
        }
        if (avr->cycle > deadline) {
            return AVRPID_SIM_TIMEOUT;
        }
    }
    return AVRPID_SIM_OK;
}

static uint16_t stack_pointer(const avr_t *avr)
{
    return (uint16_t)(avr->data[R_SPL] | (avr->data[R_SPH] << 8));
}

int avrpid_sim_run_until_clear(avr_t *avr, uint16_t flag_address, uint32_t function_address,
                               uint64_t cycle_budget, avrpid_call_cycles_t *cycles)
{
    avr_cycle_count_t deadline = avr->cycle + cycle_budget;
    avr_cycle_count_t entry_cycle = 0;
    uint16_t entry_stack = 0;
    int inside = 0;

    while (avr->data[flag_address] != 0) {
        int state;

        if (!inside && avr->pc == function_address) {
            /* The caller's call has pushed the return address: count from the first instruction. */
            inside = 1;
            entry_cycle = avr->cycle;
            entry_stack = stack_pointer(avr);
        }
        state = avr_run(avr);
        if (inside && stack_pointer(avr) > entry_stack) {
            /* Only the function's ret pops above the entry stack pointer: this count includes it. */
            uint64_t spent = avr->cycle - entry_cycle;

            inside = 0;
            cycles->calls++;
            cycles->total += spent;
            if (cycles->calls == 1 || spent < cycles->min) {
                cycles->min = spent;
            }
            if (spent > cycles->max) {
                cycles->max = spent;
            }
        }
        if (state == cpu_Done || state == cpu_Crashed) {
            return AVRPID_SIM_STOPPED;
        }
        if (avr->cycle > deadline) {
            return AVRPID_SIM_TIMEOUT;
        }
    }
    return AVRPID_SIM_OK;
}
