/* labkit firmware on the TMS320F28335: peripherals and ISRs (see lk_f28335.h, board.h).
 *
 * Seed 000 structure: CPU timer 0 at LK_RATE_HZ (the generated header's rate, which must be
 * the board's LK_F28_RATE_HZ: the build stops otherwise) -> software start of ADC SEQ1 (one conversion,
 * ADCINA2) -> SEQ1 interrupt: y, control step (firmware/core, float32 on the FPU), ePWM1
 * compare written first, then the frame queued; SCI-A sends it from its TX FIFO interrupt.
 */
#include "DSP2833x_Device.h"

#include "board.h"
#include "lk_f28335.h"
#ifdef LK_PARAMS_FILE
#include LK_PARAMS_FILE
#else
#include "labkit_params.h"
#endif

/* A controller designed for another sampling period must not reach this board. */
#define LK_STR_(x) #x
#define LK_STR(x) LK_STR_(x)
#ifndef LK_RATE_HZ
#error "labkit_params.h does not state LK_RATE_HZ (the rate it was exported for): re-export it with python -m labkit export"
#elif LK_RATE_HZ != LK_F28_RATE_HZ
#if defined(__GNUC__)
#pragma message("labkit_params.h was exported for LK_RATE_HZ = " LK_STR(LK_RATE_HZ) " Hz; this board (board.h LK_F28_RATE_HZ) runs at " LK_STR(LK_F28_RATE_HZ) " Hz")
#endif
#error "labkit_params.h: LK_RATE_HZ differs from the board's LK_F28_RATE_HZ (board.h): export the controller for this board's period, or build with -DLK_F28_RATE_HZ=<its rate>"
#endif
#if LK_RATE_HZ < 1 || LK_RATE_HZ > 20000
#error "LK_RATE_HZ: the F28335 target runs 1..20000 Hz (CPU timer 0 at 150 MHz; the control step and the ADC must fit a period)"
#endif

#ifndef LK_F28_RX_READY
#define LK_F28_RX_READY() (SciaRegs.SCIFFRX.bit.RXFFST != 0u)
#define LK_F28_RX_BYTE() (SciaRegs.SCIRXBUF.all & 0xFFu)
#define LK_F28_TX_ROOM() (SciaRegs.SCIFFTX.bit.TXFFST < 16u)
#define LK_F28_TX_BYTE(b) (SciaRegs.SCITXBUF = (uint16_t)(b))
#endif

lk_dev lk_f28_dev;

static const lk_board f28_board = {"f28335", LK_RATE_HZ, LK_F28_ADC_DESC, LK_F28_PWM_DESC,
                                   0.0f, LK_F28_PWM_VMAX, 0.0f, LK_F28_BAUD};
static const lk_defaults f28_defaults = {LK_CTRL_TYPE, LK_PARAMS, LK_PARAMS_N, LK_GOLDEN_R,
                                         LK_GOLDEN_Y, LK_GOLDEN_U, LK_GOLDEN_N, 0};
static float r_prev;

static void kick(void *arg)
{
    (void)arg;
    EALLOW;
    SciaRegs.SCIFFTX.bit.TXFFIENA = 1; /* the TX FIFO interrupt drains the queue */
    EDIS;
}

void lk_f28_init_device(void)
{
    lk_dev_init(&lk_f28_dev, &f28_board, &f28_defaults, kick, 0);
    r_prev = 0.0f;
}

void lk_f28_init_peripherals(void)
{
    EALLOW;
    /* GPIO60: scope trigger output; GPIO0 = EPWM1A; GPIO28/29 = SCIRXDA/SCITXDA */
    GpioCtrlRegs.GPBMUX2.bit.GPIO60 = 0;
    GpioCtrlRegs.GPBDIR.bit.GPIO60 = 1;
    GpioDataRegs.GPBCLEAR.bit.GPIO60 = 1;
    GpioCtrlRegs.GPAMUX1.bit.GPIO0 = 1;
    GpioCtrlRegs.GPAMUX2.bit.GPIO28 = 1;
    GpioCtrlRegs.GPAMUX2.bit.GPIO29 = 1;
    EDIS;

    /* ePWM1: up-count, TBCLK = SYSCLK, period TBPRD, A high at zero, low at CMPA */
    EPwm1Regs.TBPRD = LK_F28_PWM_TBPRD;
    EPwm1Regs.TBCTL.bit.CTRMODE = 0; /* up */
    EPwm1Regs.TBCTL.bit.HSPCLKDIV = 0;
    EPwm1Regs.TBCTL.bit.CLKDIV = 0;
    EPwm1Regs.CMPA.half.CMPA = 0;
    EPwm1Regs.AQCTLA.bit.ZRO = 2; /* set */
    EPwm1Regs.AQCTLA.bit.CAU = 1; /* clear */

    /* ADC: SEQ1, one conversion of ADCINA2, interrupt at end of sequence */
    AdcRegs.ADCMAXCONV.all = 0;
    AdcRegs.ADCCHSELSEQ1.bit.CONV00 = 2;
    AdcRegs.ADCTRL2.bit.INT_ENA_SEQ1 = 1;

    /* SCI-A: 8N1, 115200, FIFOs on */
    SciaRegs.SCICCR.all = 0x0007;
    SciaRegs.SCICTL1.all = 0x0003; /* TX, RX enable */
    SciaRegs.SCIHBAUD = (uint16_t)(LK_F28_SCI_BRR >> 8);
    SciaRegs.SCILBAUD = (uint16_t)(LK_F28_SCI_BRR & 0xFFu);
    SciaRegs.SCIFFTX.all = 0xE040; /* FIFO enabled, TX FIFO interrupt level 0 (disabled) */
    SciaRegs.SCIFFRX.all = 0x2044;
    SciaRegs.SCICTL1.all = 0x0023; /* out of reset */

    /* CPU timer 0: period = SYSCLK / LK_RATE_HZ (the header's rate) */
    CpuTimer0Regs.PRD.all = LK_F28_SYSCLK_HZ / (uint32_t)LK_RATE_HZ - 1ul;
    CpuTimer0Regs.TCR.bit.TIE = 1;
    CpuTimer0Regs.TCR.bit.TSS = 0;
}

__interrupt void lk_f28_cpu_timer0_isr(void)
{
    lk_dev_tick(&lk_f28_dev);
    AdcRegs.ADCTRL2.bit.SOC_SEQ1 = 1; /* sample y now */
    CpuTimer0Regs.TCR.bit.TIF = 1;
    PieCtrlRegs.PIEACK.all = PIEACK_GROUP1;
}

__interrupt void lk_f28_adc_isr(void)
{
    float y = (float)(AdcRegs.ADCRESULT0 >> 4) * (LK_F28_ADC_VREF / 4096.0f);
    float u = lk_dev_step(&lk_f28_dev, y);
    float c = u * ((float)LK_F28_PWM_TBPRD / LK_F28_PWM_VMAX) + 0.5f;
    uint16_t cmp = c <= 0.0f ? 0u : c >= (float)LK_F28_PWM_TBPRD ? LK_F28_PWM_TBPRD : (uint16_t)c;
    EPwm1Regs.CMPA.half.CMPA = cmp; /* output first */
    lk_dev_post(&lk_f28_dev, (float)cmp * (LK_F28_PWM_VMAX / (float)LK_F28_PWM_TBPRD));
    /* GPIO60 marks the reference step for the scope (seed 000: trigger on channel 2) */
    if (lk_f28_dev.running_step) {
        if (lk_f28_dev.r_step > r_prev)
            GpioDataRegs.GPBSET.bit.GPIO60 = 1;
        else if (lk_f28_dev.r_step < r_prev)
            GpioDataRegs.GPBCLEAR.bit.GPIO60 = 1;
        r_prev = lk_f28_dev.r_step;
    }
    AdcRegs.ADCTRL2.bit.RST_SEQ1 = 1;
    AdcRegs.ADCST.bit.INT_SEQ1_CLR = 1;
    PieCtrlRegs.PIEACK.all = PIEACK_GROUP1;
}

__interrupt void lk_f28_scia_tx_isr(void)
{
    int b = 0;
    while (LK_F28_TX_ROOM() && (b = lk_tx_next(&lk_f28_dev.tx)) >= 0)
        LK_F28_TX_BYTE((unsigned)b);
    if (b < 0)
        SciaRegs.SCIFFTX.bit.TXFFIENA = 0; /* queue empty: kick() re-enables */
    SciaRegs.SCIFFTX.bit.TXFFINTCLR = 1;
    PieCtrlRegs.PIEACK.all = PIEACK_GROUP9;
}

void lk_f28_background(void)
{
    while (LK_F28_RX_READY())
        lk_dev_rx(&lk_f28_dev, (uint8_t)LK_F28_RX_BYTE());
    lk_dev_poll(&lk_f28_dev);
}
