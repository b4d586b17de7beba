/* labkit firmware, TMS320F28335 (controlCARD on the C2000 Peripheral Explorer kit, seed 000):
 * board constants.
 *
 * y: ADCINA2, 12 bit, 0..3 V (ADC SEQ1, started by CPU timer 0 every period).
 * u: ePWM1A (GPIO0), up-count, TBPRD = 15000 TBCLK at 150 MHz (10 kHz, 14 bits), 0..3.3 V
 *    average through the RC filter of the bench's node A.
 * trigger: GPIO60, high while the reference is on its upper level (scope channel 2 of
 *    seed 000: the step's time origin).
 * serial: SCI-A (GPIO28 RX / GPIO29 TX, the controlCARD's FTDI USB), 115200 8N1.
 */
#ifndef LK_F28_BOARD_H
#define LK_F28_BOARD_H

#define LK_F28_SYSCLK_HZ 150000000ul
#define LK_F28_LSPCLK_HZ 37500000ul /* SYSCLK / 4 (reset default LOSPCP) */
/* the control rate this board is built for [Hz]; the header's LK_RATE_HZ must equal it (the
 * build stops otherwise: lk_f28335.c) and CPU timer 0 is programmed from LK_RATE_HZ */
#ifndef LK_F28_RATE_HZ
#define LK_F28_RATE_HZ 1000
#endif
#define LK_F28_ADC_VREF 3.0f
#define LK_F28_ADC_DESC "12,0,3"
#define LK_F28_PWM_TBPRD 15000u
#define LK_F28_PWM_VMAX 3.3f
#define LK_F28_PWM_DESC "14,0,3.3"
#define LK_F28_BAUD 115200ul
/* BRR = LSPCLK / (8 * baud) - 1 = 39.7 -> 40: 114329 baud (-0.8 %) */
#define LK_F28_SCI_BRR ((uint16_t)((LK_F28_LSPCLK_HZ + 4ul * LK_F28_BAUD) / (8ul * LK_F28_BAUD) - 1ul))

#endif
