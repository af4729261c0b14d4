/* board.c: the demo firmwares' ATmega328P peripherals (see board.h). */
#include "board.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#if !defined(__AVR_ATmega328P__)
#error "The demo firmwares drive ATmega328P peripherals: set [target] mcu = \"atmega328p\" to build them"
#endif
#if !defined(F_CPU) || !defined(PID_DEMO_TIMER0_PRESCALER) || !defined(PID_DEMO_TIMER0_COMPARE) || \
    !defined(PID_DEMO_INTERRUPTS_PER_SAMPLE) ||                                                        \
    (PID_DEMO_TIMER0_PRESCALER != 1 && PID_DEMO_TIMER0_PRESCALER != 8 && PID_DEMO_TIMER0_PRESCALER != 64 && \
     PID_DEMO_TIMER0_PRESCALER != 256 && PID_DEMO_TIMER0_PRESCALER != 1024)
#error "Build the demo with invoke build: it passes F_CPU and the PID_DEMO_TIMER0_* timing (prescaler 1, 8, 64, 256, 1024)"
#endif

/* Timer0's clock select (CS02..CS00) for the prescaler the build chose (checked above). */
#define TIMER0_CLOCK_SELECT                                                                               \
    ((PID_DEMO_TIMER0_PRESCALER == 1) ? 1 : (PID_DEMO_TIMER0_PRESCALER == 8) ? 2                        \
     : (PID_DEMO_TIMER0_PRESCALER == 64) ? 3 : (PID_DEMO_TIMER0_PRESCALER == 256) ? 4 : 5)
/* The ADC clock must stay within 50-200 kHz for 10-bit accuracy: the smallest divider (ADPS2..ADPS0) that
 * fits, 2, 8, 32 or 128. */
#define ADC_PRESCALER_SELECT                                                                              \
    ((F_CPU / 2 <= 200000UL) ? 1 : (F_CPU / 8 <= 200000UL) ? 3 : (F_CPU / 32 <= 200000UL) ? 5 : 7)

#define UART_BAUD 9600UL

/* Samples the timer has made due and the main loop has not served yet. */
static volatile uint8_t samples_due;
volatile uint16_t pid_demo_overruns;

ISR(TIMER0_COMPA_vect)
{
    static uint16_t interrupts;

    if (++interrupts >= PID_DEMO_INTERRUPTS_PER_SAMPLE) {
        interrupts = 0;
        if (samples_due != 0) {
            pid_demo_overruns++;
        } else {
            samples_due = 1;
        }
    }
}

static void timer0_init(void)
{
    TCCR0A = (1 << WGM01); /* CTC, TOP = OCR0A */
    TCCR0B = (uint8_t)TIMER0_CLOCK_SELECT;
    /* After the clock select: simavr (unlike the silicon) only knows the mode once TCCR0B is set. */
    OCR0A = PID_DEMO_TIMER0_COMPARE;
    TIMSK0 = (1 << OCIE0A);
}

static void pwm_init(uint16_t initial_output)
{
    DDRB |= (1 << DDB1);
    /* Fast PWM, 10-bit (mode 7), non-inverting on OC1A, no prescaler. */
    TCCR1A = (1 << COM1A1) | (1 << WGM11) | (1 << WGM10);
    TCCR1B = (1 << WGM12) | (1 << CS10);
    OCR1A = initial_output;
}

static void adc_init(void)
{
    ADMUX = (1 << REFS0); /* AVcc reference */
    ADCSRA = (uint8_t)((1 << ADEN) | ADC_PRESCALER_SELECT);
}

void board_uart_init(void)
{
    UBRR0 = (uint16_t)(F_CPU / (16UL * UART_BAUD) - 1UL);
    UCSR0B = (1 << TXEN0);
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
}

void board_init(uint16_t initial_output)
{
    timer0_init();
    pwm_init(initial_output);
    adc_init();
    sei();
}

void board_wait_for_sample(void)
{
    for (;;) {
        cli();
        if (samples_due != 0) {
            samples_due = 0;
            sei();
            return;
        }
        /*
         * Idle sleep (SM = 000) keeps Timer0 running. sei takes effect after the
         * next instruction, so no interrupt slips in between it and sleep.
         * SMCR is written whole because avr-libc's sleep macros fail -Wconversion.
         */
        SMCR = (1 << SE);
        sei();
        __asm__ __volatile__("sleep");
        SMCR = 0;
    }
}

int16_t board_adc_read(uint8_t channel)
{
    ADMUX = (uint8_t)((1 << REFS0) | channel);
    ADCSRA |= (1 << ADSC);
    while (ADCSRA & (1 << ADSC)) {
    }
    return (int16_t)ADC;
}

void board_write_output(int16_t output)
{
    OCR1A = (uint16_t)output;
}

uint8_t board_uart_try_put(char character)
{
    if (!(UCSR0A & (1 << UDRE0))) {
        return 0;
    }
    UDR0 = (uint8_t)character;
    return 1;
}
