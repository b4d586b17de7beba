/* labkit firmware, Arduino Uno (ATmega328P @ 16 MHz): board constants.
 *
 * Default bench: the seed-000 RC + Sallen-Key plant (or any 0..5 V plant): y on A0 with the
 * ADC referred to AVcc (0..5 V), u as the average of an 8-bit PWM on D3 (0..5 V; an RC
 * filter on the pin makes it a voltage).
 * Seed-003 thermal bench: define LK_BENCH_THERMAL (LM35 on A0 with the internal 1.1 V
 * reference, PWM on D3 driving the transistor of the 13 V heater: u is the heater voltage).
 */
#ifndef LK_BOARD_H
#define LK_BOARD_H

#ifndef LK_RATE_HZ_BOARD
#define LK_RATE_HZ_BOARD 1000       /* control rate [Hz], Timer1 compare A */
#endif

#define LK_TARGET_NAME "avr"
#define LK_ADC_CHANNEL 0u           /* A0 */

#ifdef LK_BENCH_THERMAL
#define LK_ADC_VREF 1.1f            /* internal reference, seed 003 */
#define LK_ADC_VREF_MV 1100u
#define LK_ADC_REFS ((1 << REFS1) | (1 << REFS0))
#define LK_ADC_DESC "10,0,1.1"
#define LK_PWM_VMAX 13.0f           /* 13 V supply through the transistor, seed 003 eq. 1 */
#define LK_PWM_VMAX_MV 13000u
#define LK_PWM_DESC "8,0,13"
#else
#define LK_ADC_VREF 5.0f            /* AVcc */
#define LK_ADC_VREF_MV 5000u
#define LK_ADC_REFS (1 << REFS0)
#define LK_ADC_DESC "10,0,5"
#define LK_PWM_VMAX 5.0f
#define LK_PWM_VMAX_MV 5000u
#define LK_PWM_DESC "8,0,5"
#endif

#define LK_ADC_LSB (LK_ADC_VREF / 1024.0f) /* ADC = Vin * 1024 / Vref (datasheet 24.7) */
#define LK_PWM_TOP 255u             /* Timer2 phase-correct PWM: duty = OCR2B / 255 exactly */
#define LK_USAFE 0.0f               /* safe output [V] */

/* D3 = PD3 = OC2B: PWM output. D8 = PB0: step marker (high during the control step: scope
 * it to see the computing time; the simavr harness counts cycles with it). */
#define LK_PWM_DDR DDRD
#define LK_PWM_BIT 3
#define LK_MARK_DDR DDRB
#define LK_MARK_PORT PORTB
#define LK_MARK_BIT 0

/* UART baud rate, build-time (-DLK_BAUD=500000, or make ... BAUD=500000): 115200 (the
 * default, UBRR 16 -> 117647 baud, +2.1 %), or 250000 / 500000, exact at 16 MHz (UBRR 7 / 3,
 * U2X) and needed by a 2 kHz stream (20000 bytes/s of frames). VER? states it (baud=). */
#ifndef LK_BAUD
#define LK_BAUD 115200ul
#endif
#if LK_BAUD != 115200ul && LK_BAUD != 250000ul && LK_BAUD != 500000ul
#error "LK_BAUD: the Uno's link runs 115200, 250000 or 500000 baud (the last two exact at 16 MHz)"
#endif
#define LK_UBRR ((F_CPU / (8ul * LK_BAUD)) - 1ul) /* U2X */
/* Timer1 in CTC mode: prescaler 8 (0.5 us ticks) from 31 Hz up, 256 (16 us ticks) below, so
 * seed 003's thermal loop runs at 1 Hz (62500 ticks) */
#if LK_RATE_HZ_BOARD >= 31
#define LK_TIMER1_PRESCALE 8ul
#define LK_TIMER1_CS (1 << CS11)
#else
#define LK_TIMER1_PRESCALE 256ul
#define LK_TIMER1_CS (1 << CS12)
#endif
#define LK_TIMER1_TOP ((uint16_t)(F_CPU / LK_TIMER1_PRESCALE / LK_RATE_HZ_BOARD - 1ul))

#define LK_RX_RING 128u             /* power of two */

#endif
