/* labkit firmware for the Arduino Uno (ATmega328P @ 16 MHz).
 *
 * Opens unchanged in the Arduino IDE (the lk_*.c/.h files beside this sketch are copies of
 * firmware/core, kept in sync by `make -C firmware sync`); the command-line build is
 * `make -C firmware arduino` (see firmware/arduino/README.md).
 *
 * Timing: Timer1 compare A at LK_RATE_HZ_BOARD (1 kHz; the header's LK_RATE_HZ must match:
 * the build stops otherwise) starts an ADC conversion on A0; the
 * ADC-complete interrupt runs the control step (seed 000 structure: timer -> ADC -> control ->
 * PWM), writes the PWM on D3 first, then queues the 10-byte sample frame (integer
 * millivolts from the ADC code and the duty). Interrupts are
 * re-enabled during the step so the UART keeps streaming; a period that arrives while a step
 * is still running is counted as an overrun (STATUS? ovr=). The UART (LK_BAUD, U2X) is
 * interrupt driven in both directions: a frame never waits, a reply never blocks the ISR.
 * Protocol and controllers: firmware/PROTOCOL.md.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>

#include "board.h"
#include "lk_dev.h"

#define LK_PROGMEM PROGMEM
/* the generated header: labkit_params.h beside the sketch, or the one given to
 * `make -C firmware arduino PARAMS=FILE.h` (-DLK_PARAMS_FILE="FILE.h") */
#ifdef LK_PARAMS_FILE
#include LK_PARAMS_FILE
#else
#include "labkit_params.h"
#endif

/* A --fixed-point header (python -m labkit export ... --fixed-point) defines LK_Q15_TYPE: the
 * sketch then runs that Q15 controller (lk_q15.h) in the ISR, integer from the ADC code to the
 * PWM duty and the frame's millivolts; its r and y are Q15 of LK_Q15_Y_FS (the ADC reference,
 * so y_q = code << 5) and u Q15 of LK_Q15_U_FS (the PWM's full duty). No golden vector: SELFTEST
 * answers ERR SELFTEST (the Q15 golden vectors are replayed by the AVR bench instead). Float
 * controllers can still be uploaded (P + COMMIT) and run with their MODE. */
#ifdef LK_Q15_TYPE
#include "lk_q15.h"
#define LK_RATE_HZ LK_Q15_RATE_HZ
/* the header's full scales must be this board's ADC reference and PWM full scale (board.h):
 * a header exported for the other bench does not compile (negative array size) */
typedef char lk_q15_y_fs_is_the_adc_reference
    [(long)(LK_Q15_Y_FS * 1000.0f + 0.5f) == (long)LK_ADC_VREF_MV ? 1 : -1];
typedef char lk_q15_u_fs_is_the_pwm_full_scale
    [(long)(LK_Q15_U_FS * 1000.0f + 0.5f) == (long)LK_PWM_VMAX_MV ? 1 : -1];
#endif

/* A controller designed for another sampling period must not reach this board: the build
 * stops. (#error cannot print macro values; the message pragma before it names both.) */
#define LK_STR_(x) #x
#define LK_STR(x) LK_STR_(x)
#ifndef LK_RATE_HZ
#error "labkit_params.h does not state LK_RATE_HZ (the rate it was exported for): re-export it with python -m labkit export"
#elif LK_RATE_HZ != LK_RATE_HZ_BOARD
#pragma message("labkit_params.h was exported for LK_RATE_HZ = " LK_STR(LK_RATE_HZ) " Hz; this board (board.h LK_RATE_HZ_BOARD) runs at " LK_STR(LK_RATE_HZ_BOARD) " Hz")
#error "labkit_params.h: LK_RATE_HZ differs from the board's LK_RATE_HZ_BOARD (both printed in the note above): export the controller for this board's period, or build with -DLK_RATE_HZ_BOARD=<its rate>"
#endif
#if LK_RATE_HZ_BOARD < 1 || LK_RATE_HZ_BOARD > 4000
#error "LK_RATE_HZ_BOARD: the Uno runs 1..4000 Hz (Timer1 counts at most 65536 ticks of 0.5 us, or of 16 us below 31 Hz; the 104 us ADC conversion and the step must fit a period)"
#endif

static float read_flash(const float *p) { return pgm_read_float(p); }

static const lk_board board = {LK_TARGET_NAME, LK_RATE_HZ_BOARD, LK_ADC_DESC, LK_PWM_DESC,
                               0.0f, LK_PWM_VMAX, LK_USAFE, LK_BAUD};
#ifdef LK_Q15_TYPE
static const lk_defaults defaults = {0, 0, 0, 0, 0, 0, 0, read_flash};
static lk_q15 q15;
#else
static const lk_defaults defaults = {LK_CTRL_TYPE, LK_PARAMS, LK_PARAMS_N, LK_GOLDEN_R,
                                     LK_GOLDEN_Y, LK_GOLDEN_U, LK_GOLDEN_N, read_flash};
#endif
static lk_dev dev;

static volatile uint8_t rx_ring[LK_RX_RING];
static volatile uint8_t rx_head, rx_tail;
static volatile uint8_t busy;

static void kick(void *arg)
{
    (void)arg;
    uint8_t s = SREG;
    cli();
    UCSR0B |= (1 << UDRIE0);
    SREG = s;
}

ISR(USART_RX_vect)
{
    uint8_t c = UDR0;
    uint8_t h = rx_head, n = (uint8_t)((h + 1u) & (LK_RX_RING - 1u));
    if (n != rx_tail) { /* a full ring drops the byte: the line then fails with ERR */
        rx_ring[h] = c;
        rx_head = n;
    }
}

ISR(USART_UDRE_vect)
{
    int b = lk_tx_next(&dev.tx);
    if (b < 0)
        UCSR0B &= (uint8_t) ~(1 << UDRIE0);
    else
        UDR0 = (uint8_t)b;
}

ISR(TIMER1_COMPA_vect)
{
    lk_dev_tick(&dev);
    if (busy)
        lk_dev_overrun(&dev); /* the previous step is still running */
    else
        ADCSRA |= (1 << ADSC);
}

/* u is within the board's range (lk_dev_step clamps it to 0..LK_PWM_VMAX, NaN never gets
 * there: the controller's guard), so d = u * 255 / VMAX + 0.5 lies in 0.5..255.5 and the
 * truncation is the rounded duty: no clamp here */
static uint8_t volts_to_duty(float u)
{
    return (uint8_t)(u * ((float)LK_PWM_TOP / LK_PWM_VMAX) + 0.5f);
}

/* the frame's millivolts from the converter codes, integer only (lk_link.h) */
#define LK_DUTY_MUL LK_DUTY_MV_MUL(LK_PWM_VMAX_MV, LK_PWM_TOP)

/* The marker (PB0, the cycles lk_sim reports) covers the control step proper: ADC code to
 * volts, the controller (lk_dev_step: watchdog, seq, the controller, clamp), volts to duty
 * and the PWM write. The frame (integer millivolts, CRC, TX queue) follows it,
 * still inside this ISR: the output is never delayed by the stream, and an overrun (STATUS?
 * ovr=) counts the whole ISR. */
ISR(ADC_vect)
{
    uint16_t raw = ADC;
    float u;
    uint8_t duty;
    busy = 1;
    sei(); /* let the UART interrupts run during the step */
    LK_MARK_PORT |= (1 << LK_MARK_BIT);
#ifdef LK_Q15_TYPE
    if (dev.mode == LK_Q15_TYPE) { /* the fixed-point path: no float in the step */
        uint8_t go = lk_dev_begin(&dev);
        duty = 0; /* the safe value, LK_USAFE = 0 V */
        if (go) {
            if (go == 2)
                lk_q15_reset(&q15); /* the first step since START */
            duty = (uint8_t)lk_q15_to_duty(
                lk_q15_step(&q15, dev.r_step_q15, lk_q15_from_code(raw, 10)), LK_PWM_TOP);
        }
    } else
#endif
    {
        u = lk_dev_step(&dev, (float)raw * LK_ADC_LSB);
        duty = volts_to_duty(u);
    }
    OCR2B = duty;
    LK_MARK_PORT &= (uint8_t) ~(1 << LK_MARK_BIT);
    lk_dev_post_mv(&dev, LK_CODE_MV(raw, LK_ADC_VREF_MV, 10), LK_DUTY_MV(duty, LK_DUTY_MUL));
    cli();
    busy = 0;
}

static void hw_init(void)
{
    cli();
    /* PWM: Timer2 phase-correct 8 bit, prescaler 1 (31.4 kHz), OC2B (D3) non-inverting */
    OCR2B = 0;
    TCCR2A = (1 << COM2B1) | (1 << WGM20);
    TCCR2B = (1 << CS20);
    LK_PWM_DDR |= (1 << LK_PWM_BIT);
    LK_MARK_DDR |= (1 << LK_MARK_BIT);
    /* ADC: reference per board.h, channel A0, prescaler 128 (125 kHz, 104 us conversion) */
    ADMUX = (uint8_t)(LK_ADC_REFS | LK_ADC_CHANNEL);
    ADCSRA = (1 << ADEN) | (1 << ADIE) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);
    DIDR0 = (1 << LK_ADC_CHANNEL);
    /* UART LK_BAUD (board.h) 8N1, double speed */
    UCSR0A = (1 << U2X0); /* U2X and the frame format before the baud rate register */
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    UBRR0H = (uint8_t)(LK_UBRR >> 8);
    UBRR0L = (uint8_t)LK_UBRR;
    UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);
    /* Timer1: CTC on OCR1A, prescaler per board.h */
    TCCR1A = 0;
    TCCR1B = (1 << WGM12) | LK_TIMER1_CS;
    OCR1A = LK_TIMER1_TOP;
    TCNT1 = 0;
    TIMSK1 = (1 << OCIE1A);
}

void setup(void)
{
    lk_dev_init(&dev, &board, &defaults, kick, 0);
#ifdef LK_Q15_TYPE
    {
        int16_t w[LK_Q15_NPARAMS];
        uint8_t i;
        for (i = 0; i < LK_Q15_NPARAMS; i++)
            w[i] = (int16_t)pgm_read_word(&LK_Q15_PARAMS[i]);
        if (lk_q15_init(&q15, LK_Q15_TYPE, w, LK_Q15_NPARAMS) == 0)
            lk_dev_set_q15(&dev, LK_Q15_TYPE, LK_Q15_Y_FS);
    }
#endif
    hw_init();
    sei();
    lk_dev_boot(&dev);
}

void loop(void)
{
    while (rx_tail != rx_head) {
        uint8_t c = rx_ring[rx_tail];
        rx_tail = (uint8_t)((rx_tail + 1u) & (LK_RX_RING - 1u));
        lk_dev_rx(&dev, c);
    }
    lk_dev_poll(&dev);
}
