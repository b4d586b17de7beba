/* Host stub of TI's DSP2833x_Device.h: only the registers and bit fields that
 * firmware/f28335 uses, with TI's names, as plain memory, so the F28335 control path compiles
 * and runs on the host (make -C firmware f28335). The real header comes with TI's
 * C2000Ware / controlSUITE (DSP2833x_headers); the CCS project uses that one. */
#ifndef DSP2833x_DEVICE_H
#define DSP2833x_DEVICE_H

#include <stdint.h>

typedef uint16_t Uint16;
typedef uint32_t Uint32;

#define EALLOW do { } while (0)
#define EDIS do { } while (0)
#define PIEACK_GROUP1 0x0001u
#define PIEACK_GROUP9 0x0100u

struct CPUTIMER_REGS {
    union { Uint32 all; } PRD;
    union { Uint16 all; struct { Uint16 rsvd1 : 4, TSS : 1, TRB : 1, rsvd2 : 4, SOFT : 1,
                                  FREE : 1, rsvd3 : 2, TIE : 1, TIF : 1; } bit; } TCR;
};

struct ADC_REGS {
    union { Uint16 all; struct { Uint16 EXT_SOC_SEQ1 : 1, RST_SEQ2 : 1, SOC_SEQ2 : 1,
                                  rsvd1 : 1, INT_MOD_SEQ2 : 1, rsvd2 : 1, INT_ENA_SEQ2 : 1,
                                  EPWM_SOCB_SEQ2 : 1, EPWM_SOCA_SEQ1 : 1, INT_MOD_SEQ1 : 1,
                                  rsvd3 : 1, INT_ENA_SEQ1 : 1, rsvd4 : 1, SOC_SEQ1 : 1,
                                  RST_SEQ1 : 1, EPWM_SOCB_SEQ : 1; } bit; } ADCTRL2;
    union { Uint16 all; } ADCMAXCONV;
    union { Uint16 all; struct { Uint16 CONV00 : 4, CONV01 : 4, CONV02 : 4,
                                  CONV03 : 4; } bit; } ADCCHSELSEQ1;
    union { Uint16 all; struct { Uint16 INT_SEQ1 : 1, INT_SEQ2 : 1, SEQ1_BSY : 1,
                                  SEQ2_BSY : 1, INT_SEQ1_CLR : 1, INT_SEQ2_CLR : 1,
                                  EOS_BUF1 : 1, EOS_BUF2 : 1, rsvd : 8; } bit; } ADCST;
    Uint16 ADCRESULT0; /* 12-bit result left-justified (bits 15..4) */
};

struct EPWM_REGS {
    union { Uint16 all; struct { Uint16 CTRMODE : 2, PHSEN : 1, PRDLD : 1, SYNCOSEL : 2,
                                  SWFSYNC : 1, HSPCLKDIV : 3, CLKDIV : 3, PHSDIR : 1,
                                  FREE_SOFT : 2; } bit; } TBCTL;
    Uint16 TBPRD;
    union { Uint32 all; struct { Uint16 CMPAHR; Uint16 CMPA; } half; } CMPA;
    union { Uint16 all; struct { Uint16 ZRO : 2, PRD : 2, CAU : 2, CAD : 2, CBU : 2,
                                  CBD : 2, rsvd : 4; } bit; } AQCTLA;
};

struct SCI_REGS {
    union { Uint16 all; } SCICCR;
    union { Uint16 all; } SCICTL1;
    Uint16 SCIHBAUD, SCILBAUD;
    union { Uint16 all; } SCIRXBUF;
    Uint16 SCITXBUF;
    union { Uint16 all; struct { Uint16 TXFFIL : 5, TXFFIENA : 1, TXFFINTCLR : 1, TXFFINT : 1,
                                  TXFFST : 5, TXFIFOXRESET : 1, SCIFFENA : 1,
                                  SCIRST : 1; } bit; } SCIFFTX;
    union { Uint16 all; struct { Uint16 RXFFIL : 5, RXFFIENA : 1, RXFFINTCLR : 1, RXFFINT : 1,
                                  RXFFST : 5, RXFIFORESET : 1, RXFFOVRCLR : 1,
                                  RXFFOVF : 1; } bit; } SCIFFRX;
};

struct GPIO_CTRL_REGS {
    union { Uint32 all; struct { Uint32 GPIO0 : 2, rest : 30; } bit; } GPAMUX1;
    union { Uint32 all; struct { Uint32 rsvd : 24, GPIO28 : 2, GPIO29 : 2, rest : 4; } bit; } GPAMUX2;
    union { Uint32 all; struct { Uint32 rsvd : 24, GPIO60 : 2, rest : 6; } bit; } GPBMUX2;
    union { Uint32 all; struct { Uint32 rsvd : 28, GPIO60 : 1, rest : 3; } bit; } GPBDIR;
};

struct GPIO_DATA_REGS {
    union { Uint32 all; struct { Uint32 rsvd : 28, GPIO60 : 1, rest : 3; } bit; } GPBDAT;
    union { Uint32 all; struct { Uint32 rsvd : 28, GPIO60 : 1, rest : 3; } bit; } GPBSET;
    union { Uint32 all; struct { Uint32 rsvd : 28, GPIO60 : 1, rest : 3; } bit; } GPBCLEAR;
};

struct PIE_CTRL_REGS {
    union { Uint16 all; } PIEACK;
};

/* The register files (in the real header: extern volatile, placed by the linker command file
 * DSP2833x_Headers_nonBIOS.cmd). Defined by the host test. */
extern volatile struct CPUTIMER_REGS CpuTimer0Regs;
extern volatile struct ADC_REGS AdcRegs;
extern volatile struct EPWM_REGS EPwm1Regs;
extern volatile struct SCI_REGS SciaRegs;
extern volatile struct GPIO_CTRL_REGS GpioCtrlRegs;
extern volatile struct GPIO_DATA_REGS GpioDataRegs;
extern volatile struct PIE_CTRL_REGS PieCtrlRegs;

#endif

/* SCI FIFO access: the real FIFO counts itself; on the host the test provides the FIFO. */
#ifdef LK_F28335_HOST
int lk_stub_rx_ready(void);
unsigned lk_stub_rx_byte(void);
int lk_stub_tx_room(void);
void lk_stub_tx_byte(unsigned b);
#define LK_F28_RX_READY() lk_stub_rx_ready()
#define LK_F28_RX_BYTE() lk_stub_rx_byte()
#define LK_F28_TX_ROOM() lk_stub_tx_room()
#define LK_F28_TX_BYTE(b) lk_stub_tx_byte(b)
#endif
