/* labkit firmware on the TMS320F28335: peripheral setup and interrupt service routines around
 * the portable core (firmware/core). main.c (CCS project) wires them into the PIE table; the
 * host tests call them directly against stub registers (host/DSP2833x_Device.h). */
#ifndef LK_F28335_H
#define LK_F28335_H

#include "lk_dev.h"

#ifndef __interrupt
#ifdef LK_F28335_HOST
#define __interrupt
#endif
#endif

extern lk_dev lk_f28_dev;

void lk_f28_init_peripherals(void); /* CPU timer 0, ADC SEQ1 on ADCINA2, ePWM1, SCI-A, GPIO60 */
void lk_f28_init_device(void);      /* the core, with labkit_params.h as defaults */
void lk_f28_background(void);       /* main loop body: SCI-A RX -> commands, # lines */

__interrupt void lk_f28_cpu_timer0_isr(void); /* start of conversion, SEQ1 */
__interrupt void lk_f28_adc_isr(void);        /* control step, ePWM1, frame */
__interrupt void lk_f28_scia_tx_isr(void);    /* TX FIFO refill from the core's queue */

#endif
