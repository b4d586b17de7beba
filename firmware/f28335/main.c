/* labkit firmware for the TMS320F28335 (CCS project, with TI's DSP2833x headers and common
 * sources: DSP2833x_SysCtrl.c, DSP2833x_PieCtrl.c, DSP2833x_PieVect.c, DSP2833x_DefaultIsr.c,
 * DSP2833x_CpuTimers.c, DSP2833x_Adc.c, DSP2833x_GlobalVariableDefs.c,
 * DSP2833x_Headers_nonBIOS.cmd, F28335.cmd, and ../core/*.c). See firmware/f28335/README.md.
 *
 * Not compiled on the host: the host tests build lk_f28335.c (all the control path) against
 * host/DSP2833x_Device.h instead.
 */
#include "DSP2833x_Device.h"
#include "DSP2833x_Examples.h"

#include "lk_f28335.h"

void main(void)
{
    InitSysCtrl();          /* 150 MHz, peripheral clocks */
    InitAdc();              /* ADC power-up and calibration (DSP2833x_Adc.c) */
    DINT;
    InitPieCtrl();
    IER = 0x0000;
    IFR = 0x0000;
    InitPieVectTable();
    EALLOW;
    PieVectTable.TINT0 = &lk_f28_cpu_timer0_isr;
    PieVectTable.SEQ1INT = &lk_f28_adc_isr;
    PieVectTable.TXAINT = &lk_f28_scia_tx_isr;
    EDIS;

    lk_f28_init_device();
    lk_f28_init_peripherals();

    PieCtrlRegs.PIEIER1.bit.INTx1 = 1; /* SEQ1INT */
    PieCtrlRegs.PIEIER1.bit.INTx7 = 1; /* TINT0 */
    PieCtrlRegs.PIEIER9.bit.INTx2 = 1; /* SCITXINTA */
    IER |= M_INT1 | M_INT9;
    EINT;
    ERTM;

    lk_dev_boot(&lk_f28_dev);
    for (;;)
        lk_f28_background();
}
