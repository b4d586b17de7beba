/* Host test of the F28335 control path: lk_f28335.c (peripheral setup, CPU-timer, ADC and
 * SCI-A ISRs) against the stub registers of DSP2833x_Device.h, in closed loop with the
 * seed-001 plant 1.2592/(0.21 s + 1) discretised by ZOH at h = 1 ms (errata 001:
 * phi = 0.9952494, gamma = 0.0059819), with the default header's PI (Kp = 0.3335,
 * Ti = 0.21 s: the cancellation design of seed 001 3.2.2). Last line: "N passed, M failed". */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "DSP2833x_Device.h"
#include "board.h"
#include "lk_f28335.h"
#include "lk_link.h"

volatile struct CPUTIMER_REGS CpuTimer0Regs;
volatile struct ADC_REGS AdcRegs;
volatile struct EPWM_REGS EPwm1Regs;
volatile struct SCI_REGS SciaRegs;
volatile struct GPIO_CTRL_REGS GpioCtrlRegs;
volatile struct GPIO_DATA_REGS GpioDataRegs;
volatile struct PIE_CTRL_REGS PieCtrlRegs;

static int npass, nfail;
#define CHECK(c, ...)                                                                   \
    do {                                                                                \
        if (c) { npass++; } else {                                                      \
            nfail++; printf("FAIL %s:%d: ", __FILE__, __LINE__); printf(__VA_ARGS__);   \
            printf("\n"); }                                                             \
    } while (0)

/* the SCI FIFOs */
static unsigned char rxq[4096], txq[1 << 16];
static size_t rx_h, rx_t, tx_n;
int lk_stub_rx_ready(void) { return rx_t != rx_h; }
unsigned lk_stub_rx_byte(void) { return rxq[rx_t++ % sizeof rxq]; }
int lk_stub_tx_room(void) { return 1; }
void lk_stub_tx_byte(unsigned b) { if (tx_n < sizeof txq) txq[tx_n++] = (unsigned char)b; }

static void drain_tx(void)
{
    while (SciaRegs.SCIFFTX.bit.TXFFIENA)
        lk_f28_scia_tx_isr();
}

/* frames and lines out of txq (protocol 2: 10-byte frames, 16-bit seq, "*HH" on lines) */
static long frames, lost, corrupt, badlines;
static int have_seq;
static unsigned seq;
static double fy, fu;
static char last_line[128];

static void end_line(size_t n)
{
    uint8_t tl = 0;
    last_line[n] = 0;
    if (lk_line_check(last_line, (uint8_t)n, &tl))
        last_line[tl] = 0; /* the checksum holds: keep the text */
    else
        badlines++;
}

static void parse_tx(void)
{
    size_t i = 0, n = 0;
    while (i < tx_n) {
        if (txq[i] == LK_FRAME_SYNC && i + LK_FRAME_LEN <= tx_n) {
            uint8_t f[LK_FRAME_LEN];
            unsigned k, s;
            for (k = 0; k < LK_FRAME_LEN; k++)
                f[k] = txq[i + k];
            if (lk_crc8(f + 1, 8) != f[9]) {
                corrupt++;
            } else {
                s = (unsigned)f[1] | (unsigned)f[2] << 8;
                if (have_seq && s != ((seq + 1) & 0xFFFFu))
                    lost++;
                have_seq = 1;
                seq = s;
                frames++;
                fy = (int16_t)(f[5] | f[6] << 8) / 1000.0;
                fu = (int16_t)(f[7] | f[8] << 8) / 1000.0;
            }
            i += LK_FRAME_LEN;
            continue;
        }
        if (txq[i] == '\n') {
            end_line(n);
            n = 0;
        } else if (n < sizeof last_line - 1) {
            last_line[n++] = (char)txq[i];
        }
        i++;
    }
    tx_n = 0;
}

/* a command line ("TEXT\n") sent with its checksum "TEXT*HH\n"; "" sends nothing */
static const char *cmd(const char *s)
{
    size_t n = strcspn(s, "\n");
    if (n) {
        static const char hx[] = "0123456789ABCDEF";
        uint8_t c = lk_crc8_str(s, (uint8_t)n);
        size_t i;
        for (i = 0; i < n; i++)
            rxq[rx_h++ % sizeof rxq] = (unsigned char)s[i];
        rxq[rx_h++ % sizeof rxq] = '*';
        rxq[rx_h++ % sizeof rxq] = (unsigned char)hx[c >> 4];
        rxq[rx_h++ % sizeof rxq] = (unsigned char)hx[c & 15];
        rxq[rx_h++ % sizeof rxq] = '\n';
    }
    lk_f28_background();
    drain_tx();
    parse_tx();
    return last_line;
}

static double x; /* plant state = y [V] */
static unsigned trig_set, trig_clear, no_soc;

static void period(void)
{
    double u;
    int code = (int)(x / 3.0 * 4096.0); /* the ADC: 12 bit over 0..3 V */
    if (code < 0) code = 0;
    if (code > 4095) code = 4095;
    lk_f28_cpu_timer0_isr();
    if (AdcRegs.ADCTRL2.bit.SOC_SEQ1 != 1)
        no_soc++;
    AdcRegs.ADCTRL2.bit.SOC_SEQ1 = 0;
    AdcRegs.ADCRESULT0 = (Uint16)(code << 4);
    lk_f28_adc_isr();
    if (GpioDataRegs.GPBSET.bit.GPIO60) { trig_set++; GpioDataRegs.GPBSET.bit.GPIO60 = 0; }
    if (GpioDataRegs.GPBCLEAR.bit.GPIO60) { trig_clear++; GpioDataRegs.GPBCLEAR.bit.GPIO60 = 0; }
    u = EPwm1Regs.CMPA.half.CMPA * (3.3 / 15000.0);
    x = 0.9952494 * x + 0.0059819 * u;
    drain_tx();
}

#ifdef LK_TEST_EXPECT_PRD
/* The build with another header (make: test_f28335_rate): CPU timer 0 follows the header's
 * LK_RATE_HZ, the board reports that rate, the header's golden vector replays, one frame
 * per period. */
int main(void)
{
    int k;
    char want[96];
    const char *l;
    lk_f28_init_device();
    lk_f28_init_peripherals();
    CHECK(CpuTimer0Regs.PRD.all == LK_TEST_EXPECT_PRD, "CPU timer 0 period %lu, want %lu",
          (unsigned long)CpuTimer0Regs.PRD.all, (unsigned long)LK_TEST_EXPECT_PRD);
    lk_dev_boot(&lk_f28_dev);
    drain_tx();
    parse_tx();
    snprintf(want, sizeof want, "OK VER fw=2.0.0 proto=2 target=f28335 rate=%lu adc=12,0,3 pwm=14,0,3.3 baud=115200",
             (unsigned long)(150000000ul / (LK_TEST_EXPECT_PRD + 1ul)));
    l = cmd("VER?\n");
    CHECK(strcmp(l, want) == 0, "VER [%s]", l);
    l = cmd("SELFTEST\n");
    CHECK(strncmp(l, "OK SELFTEST pass", 16) == 0, "SELFTEST of the header [%s]", l);
    CHECK(strcmp(cmd("START\n"), "OK START") == 0, "START");
    for (k = 0; k < 500; k++)
        period();
    parse_tx();
    CHECK(frames == 500 && lost == 0 && corrupt == 0 && badlines == 0,
          "frames %ld lost %ld corrupt %ld", frames, lost, corrupt);
    printf("f28335 host at %lu Hz: timer period %lu, %ld frames\n",
           (unsigned long)(150000000ul / (LK_TEST_EXPECT_PRD + 1ul)),
           (unsigned long)CpuTimer0Regs.PRD.all, frames);
    printf("%d passed, %d failed\n", npass, nfail);
    return nfail != 0;
}
#else
int main(void)
{
    int k;
    const char *l;
    lk_f28_init_device();
    lk_f28_init_peripherals();
    CHECK(CpuTimer0Regs.PRD.all == 149999u, "CPU timer 0 period %u", (unsigned)CpuTimer0Regs.PRD.all);
    CHECK(AdcRegs.ADCCHSELSEQ1.bit.CONV00 == 2 && AdcRegs.ADCTRL2.bit.INT_ENA_SEQ1 == 1,
          "SEQ1 converts ADCINA2 with its interrupt");
    CHECK(EPwm1Regs.TBPRD == 15000u && EPwm1Regs.AQCTLA.bit.ZRO == 2 && EPwm1Regs.AQCTLA.bit.CAU == 1,
          "ePWM1 up-count 15000, set at zero, clear at CMPA");
    CHECK(SciaRegs.SCILBAUD == 40u && SciaRegs.SCIHBAUD == 0u, "SCI-A BRR 40 (114329 baud)");
    CHECK(GpioCtrlRegs.GPBDIR.bit.GPIO60 == 1 && GpioDataRegs.GPBCLEAR.bit.GPIO60 == 1,
          "GPIO60 output, low");
    GpioDataRegs.GPBCLEAR.bit.GPIO60 = 0;
    lk_dev_boot(&lk_f28_dev);
    drain_tx();
    parse_tx();
    CHECK(strcmp(last_line, "# labkit-fw 2.0.0 proto=2 boot") == 0, "banner [%s]", last_line);
    l = cmd("VER?\n");
    CHECK(strcmp(l, "OK VER fw=2.0.0 proto=2 target=f28335 rate=1000 adc=12,0,3 pwm=14,0,3.3 baud=115200") == 0,
          "VER [%s]", l);
    l = cmd("SELFTEST\n");
    CHECK(strcmp(l, "OK SELFTEST pass n=32") == 0, "SELFTEST of the f28335 header [%s]", l);
    l = cmd("STATUS?\n");
    CHECK(strncmp(l, "OK STATUS state=IDLE mode=PID fault=NONE wd=1000 seq=0 ovr=0 coef=PID n=8 crc=", 78) == 0,
          "STATUS [%s]", l);
    CHECK(strcmp(cmd("REF 1.0\n"), "OK REF") == 0, "REF");
    CHECK(strcmp(cmd("START\n"), "OK START") == 0, "START");
    for (k = 0; k < 4000; k++) {
        period();
        if (k % 200 == 199)
            cmd("PING\n");
    }
    parse_tx();
    /* closed-loop time constant tau/(K Kp) = 0.5 s: after 4 s, 8 time constants */
    CHECK(fabs(fy - 1.0) < 0.002, "closed loop y = %.4f V for r = 1 V", fy);
    CHECK(fabs(fu - 1.0 / 1.2592) < 0.01, "u = %.4f V = r/K", fu);
    CHECK(frames == 4000 && lost == 0 && corrupt == 0, "frames %ld lost %ld corrupt %ld",
          frames, lost, corrupt);
    CHECK(no_soc == 0, "every timer ISR started SEQ1 (%u missed)", no_soc);
    CHECK(trig_set == 1 && trig_clear == 0, "GPIO60 rises once at the step (%u, %u)", trig_set,
          trig_clear);
    cmd("REF 0.5\n");
    period();
    CHECK(trig_clear == 1, "GPIO60 falls at the step down");
    /* watchdog: no command for 1000 ms */
    for (k = 0; k < 1001; k++)
        period();
    cmd("");
    CHECK(strcmp(last_line, "# FAULT WATCHDOG") == 0, "watchdog line [%s]", last_line);
    CHECK(EPwm1Regs.CMPA.half.CMPA == 0, "safe output after the watchdog (CMPA %u)",
          (unsigned)EPwm1Regs.CMPA.half.CMPA);
    l = cmd("STATUS?\n");
    CHECK(strstr(l, "state=SAFE") && strstr(l, "fault=WATCHDOG"), "STATUS [%s]", l);
    CHECK(badlines == 0, "%ld reply lines with a bad checksum", badlines);
    printf("f28335 host: closed loop y = %.4f V, %ld frames\n", fy, frames);
    printf("%d passed, %d failed\n", npass, nfail);
    return nfail != 0;
}
#endif
