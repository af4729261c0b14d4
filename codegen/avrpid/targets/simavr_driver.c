/*
 * C half of avrpid.simavr: loops that step libsimavr one instruction at a
 * time belong here, not in Python. Compiled by cffi (API mode).
 */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>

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

static void call_timer_before(avrpid_call_timer_t *timer, const avr_t *avr)
{
    if (!timer->inside && avr->pc == timer->address) {
        /* The caller's call has pushed the return address: count from the first instruction. */
        timer->inside = 1;
        timer->entry_cycle = avr->cycle;
        timer->entry_stack = stack_pointer(avr);
    }
}

static void call_timer_after(avrpid_call_timer_t *timer, const avr_t *avr)
{
    /* Only the function's ret pops above the entry stack pointer: the count includes it. */
    if (timer->inside && stack_pointer(avr) > timer->entry_stack) {
        avrpid_call_cycles_t *cycles = &timer->cycles;
        uint64_t spent = avr->cycle - timer->entry_cycle;

        timer->inside = 0;
        cycles->calls++;
        cycles->total += spent;
        if (cycles->calls == 1 || spent < cycles->min) {
            cycles->min = spent;
        }
        if (spent > cycles->max) {
            cycles->max = spent;
        }
    }
}

static void log_successor(avrpid_successor_log_t *log, uint32_t from, uint32_t to, avr_cycle_count_t cycles)
{
    uint32_t index;

    if (log == NULL || from < log->start || from >= log->end) {
        return;
    }
    index = (from - log->start) / 2;
    if (log->first[index] == 0) {
        log->first[index] = to;
        log->first_cycles[index] = (uint8_t)cycles;
    } else if (log->first[index] != to) {
        log->second[index] = to;
        log->second_cycles[index] = (uint8_t)cycles;
    }
}

int avrpid_sim_run_until_clear(avr_t *avr, uint16_t flag_address, uint32_t function_address,
                               uint64_t cycle_budget, avrpid_call_cycles_t *cycles,
                               avrpid_successor_log_t *log)
{
    avr_cycle_count_t deadline = avr->cycle + cycle_budget;
    avrpid_call_timer_t timer;

    memset(&timer, 0, sizeof timer);
    timer.address = function_address;
    timer.cycles = *cycles;
    while (avr->data[flag_address] != 0) {
        int state;
        uint32_t from = avr->pc;
        avr_cycle_count_t before = avr->cycle;

        call_timer_before(&timer, avr);
        state = avr_run(avr);
        call_timer_after(&timer, avr);
        log_successor(log, from, avr->pc, avr->cycle - before);
        if (state == cpu_Done || state == cpu_Crashed) {
            *cycles = timer.cycles;
            return AVRPID_SIM_STOPPED;
        }
        if (avr->cycle > deadline) {
            *cycles = timer.cycles;
            return AVRPID_SIM_TIMEOUT;
        }
    }
    *cycles = timer.cycles;
    return AVRPID_SIM_OK;
}

/* The PIL must run as fast as the host can, not at the simulated clock's real-time pace. */
static void sleep_not(avr_t *avr, avr_cycle_count_t how_long)
{
    (void)avr;
    (void)how_long;
}

static void on_adc_start(struct avr_irq_t *irq, uint32_t value, void *param)
{
    avrpid_pil_t *pil = param;
    union {
        avr_adc_mux_t mux;
        uint32_t value;
    } start;

    (void)irq;
    start.value = value;
    pil->adc_channel = (uint8_t)start.mux.src;
    pil->event = AVRPID_PIL_ADC_START;
}

enum { OCR1AL_ADDRESS = 0x88, OCR1AH_ADDRESS = 0x89 };

static void on_pwm_write(struct avr_irq_t *irq, uint32_t value, void *param)
{
    avrpid_pil_t *pil = param;

    (void)irq;
    /* avr-gcc writes the high byte first, so it is in place when the low byte arrives. */
    pil->pwm_value = (uint16_t)((pil->avr->data[OCR1AH_ADDRESS] << 8) | (value & 0xFFu));
    pil->event = AVRPID_PIL_PWM_WRITE;
}

static void on_uart_output(struct avr_irq_t *irq, uint32_t value, void *param)
{
    avrpid_pil_t *pil = param;

    (void)irq;
    if (pil->uart_length < sizeof pil->uart) {
        pil->uart[pil->uart_length++] = (char)(value & 0xFFu);
    }
}

void avrpid_pil_attach(avrpid_pil_t *pil, avr_t *avr, uint32_t step_address, uint32_t avcc_millivolts)
{
    int channel;
    uint32_t uart_flags = 0;

    memset(pil, 0, sizeof *pil);
    pil->avr = avr;
    pil->step.address = step_address;
    avr->avcc = avcc_millivolts;
    avr->sleep = sleep_not;
    for (channel = 0; channel < 8; channel++) {
        pil->adc[channel] = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + channel);
    }
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER), on_adc_start, pil);
    avr_irq_register_notify(avr_iomem_getirq(avr, OCR1AL_ADDRESS, NULL, AVR_IOMEM_IRQ_ALL), on_pwm_write, pil);
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &uart_flags);
    uart_flags &= ~(uint32_t)AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &uart_flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_output, pil);
}

int avrpid_pil_run(avrpid_pil_t *pil, avr_cycle_count_t until)
{
    avr_t *avr = pil->avr;

    pil->event = AVRPID_PIL_UNTIL;
    while (avr->cycle < until) {
        avr_cycle_count_t before = avr->cycle;
        int asleep = avr->state == cpu_Sleeping;
        int state;

        call_timer_before(&pil->step, avr);
        state = avr_run(avr);
        call_timer_after(&pil->step, avr);
        if (asleep) {
            pil->sleeping += avr->cycle - before;
        } else if (avr->state == cpu_Sleeping) {
            /* simavr runs the 1-cycle SLEEP and the first stretch of sleep in one call. */
            pil->sleeping += avr->cycle - before - 1;
        }
        if (state == cpu_Done || state == cpu_Crashed) {
            return AVRPID_PIL_STOPPED;
        }
        if (pil->event != AVRPID_PIL_UNTIL) {
            return pil->event;
        }
    }
    return AVRPID_PIL_UNTIL;
}

void avrpid_pil_set_adc(avrpid_pil_t *pil, uint8_t channel, uint32_t millivolts)
{
    avr_raise_irq(pil->adc[channel & 7u], millivolts);
}
