/* lk_sim: software in the loop for the labkit Arduino firmware, on libsimavr.
 *
 * Loads the real ATmega328P ELF, closes the loop with a simulated plant (a discrete state
 * space stepped every dt of simulated time; its input is the PWM duty OCR2B/255 * 5 V, its
 * output feeds the ADC channel 0 in millivolts) and connects the UART:
 *
 *   lk_sim ELF pty   [opts]  bridge the UART to a pseudo-terminal; prints "PTY /dev/pts/N"
 *                            and runs in real time (--speed X) until killed; SIGUSR1 resets
 *                            the MCU (the firmware reboots: a "device reset" for the host)
 *   lk_sim ELF test  [opts]  C-driven checks in simulated time (handshake, SELFTEST, upload,
 *                            closed-loop step, 10 s stream at 1 kHz, watchdog, garbage,
 *                            bit flips of command lines, unstable coefficients, cycles per
 *                            control step, stack margin), protocol 2 ("*HH" line checksums,
 *                            10-byte frames with a 16-bit seq);
 *                            prints "METRIC name value unit" lines and "N passed, M failed"
 *
 *   lk_sim ELF stream [opts] the fast link: boot, VER? (its rate= and baud= must be --rate and
 *                            --baud), the header's controller STARTed, --stream-seconds of
 *                            stream; prints "METRIC stream_loss_frames_<N>khz[_TAG] ..." and
 *                            the marked step's cycles (--tag TAG: a suffix of the names)
 *
 * Options: --rate HZ and --baud B (what the ELF was built for: default 1000 and 115200),
 * --plant FILE (text: "dt <s> n <n> A <n*n> B <n> C <n> D <1>", default the first
 * order 1.2592/(0.21 s + 1) of seed 001 at dt = 50 us), --speed X (pty mode, default 1),
 * --stack-end HEX (address of _end, for the stack margin), --stream-seconds S (test mode).
 */
#define _DEFAULT_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_cycle_timers.h"
#include "sim_elf.h"
#include "sim_interrupts.h"
#include "sim_irq.h"

#include "lk_link.h"

#define F_CPU 16000000u
#define OCR2B_ADDR 0xB4u
#define RAMEND_ADDR 0x8FFu
#define BYTE_CYCLES 1360u /* host -> AVR pacing: 10 bits at 117647 baud (UBRR 16, U2X) */
#define MAXN 8

/* ---------------------------------------------------------------- plant */
static struct {
    int n;
    double dt, A[MAXN * MAXN], B[MAXN], C[MAXN], D, x[MAXN];
    double u, y;
} plant;

static void plant_default(void)
{
    double K = 1.2592, tau = 0.21; /* seed 001, example 4.1 */
    memset(&plant, 0, sizeof plant);
    plant.n = 1;
    plant.dt = 50e-6;
    plant.A[0] = exp(-plant.dt / tau);
    plant.B[0] = K * (1.0 - plant.A[0]);
    plant.C[0] = 1.0;
}

static int plant_load(const char *path)
{
    FILE *f = fopen(path, "r");
    char key[16];
    int i, n;
    if (!f) {
        fprintf(stderr, "lk_sim: cannot open plant file %s: %s\n", path, strerror(errno));
        return 0;
    }
    memset(&plant, 0, sizeof plant);
    if (fscanf(f, " dt %lf n %d", &plant.dt, &n) != 2 || n < 1 || n > MAXN || !(plant.dt > 0)) {
        fprintf(stderr, "lk_sim: %s: expected 'dt <s> n <1..%d>' first\n", path, MAXN);
        fclose(f);
        return 0;
    }
    plant.n = n;
    if (fscanf(f, " %15s", key) != 1 || strcmp(key, "A"))
        goto bad;
    for (i = 0; i < n * n; i++)
        if (fscanf(f, " %lf", &plant.A[i]) != 1)
            goto bad;
    if (fscanf(f, " %15s", key) != 1 || strcmp(key, "B"))
        goto bad;
    for (i = 0; i < n; i++)
        if (fscanf(f, " %lf", &plant.B[i]) != 1)
            goto bad;
    if (fscanf(f, " %15s", key) != 1 || strcmp(key, "C"))
        goto bad;
    for (i = 0; i < n; i++)
        if (fscanf(f, " %lf", &plant.C[i]) != 1)
            goto bad;
    if (fscanf(f, " %15s %lf", key, &plant.D) != 2 || strcmp(key, "D"))
        goto bad;
    fclose(f);
    return 1;
bad:
    fprintf(stderr, "lk_sim: %s: expected A (n*n values) B (n) C (n) D (1)\n", path);
    fclose(f);
    return 0;
}

/* ---------------------------------------------------------------- simulator state */
static avr_t *avr;
static avr_irq_t *adc_in, *uart_in;
static int uart_xon = 1;
static uint64_t plant_cycles;

/* host -> AVR byte queue */
static uint8_t inq[1 << 16];
static size_t inq_head, inq_tail;
/* AVR -> host bytes (pty mode) */
static uint8_t outq[1 << 20];
static size_t outq_head, outq_tail;
static int mode_pty;
static double g_rate = 1000.0; /* what the ELF was built for (--rate, --baud) */
static long g_baud = 115200;
static const char *g_tag = ""; /* --tag: suffix of the stream mode's metric names */

/* stream parser (test mode) */
static struct {
    uint8_t f[LK_FRAME_LEN];
    int in_frame, nf;
    char line[256];
    int nl;
    long frames, lost, corrupt, bytes, badlines;
    int have_seq;
    uint16_t seq;
    double r, y, u; /* last frame [V] */
} sp;
#define NLINES 64
static char lines[NLINES][256];
static int lines_head, lines_tail;

/* cycle marker (PB0) and nested interrupts */
static struct {
    int high, nested;
    uint64_t t0, nest_t0, nest_sum;
    uint64_t min, max, sum;
    long count;
} mk;

static uint64_t now_cycles(void) { return avr->cycle; }
static double now_s(void) { return (double)avr->cycle / F_CPU; }

static avr_cycle_count_t plant_tick(struct avr_t *a, avr_cycle_count_t when, void *param)
{
    double xn[MAXN];
    int i, j, n = plant.n;
    uint32_t mv;
    (void)param;
    plant.u = a->data[OCR2B_ADDR] * (5.0 / 255.0);
    for (i = 0; i < n; i++) {
        double s = plant.B[i] * plant.u;
        for (j = 0; j < n; j++)
            s += plant.A[i * n + j] * plant.x[j];
        xn[i] = s;
    }
    plant.y = plant.D * plant.u;
    for (i = 0; i < n; i++) {
        plant.x[i] = xn[i];
        plant.y += plant.C[i] * xn[i];
    }
    mv = plant.y <= 0 ? 0u : plant.y >= 5.0 ? 5000u : (uint32_t)(plant.y * 1000.0 + 0.5);
    avr_raise_irq(adc_in, mv);
    return when + plant_cycles;
}

static avr_cycle_count_t byte_pump(struct avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    if (inq_tail != inq_head && uart_xon) {
        avr_raise_irq(uart_in, inq[inq_tail]);
        inq_tail = (inq_tail + 1) % sizeof inq;
    }
    return when + BYTE_CYCLES;
}

static void on_xon(struct avr_irq_t *irq, uint32_t v, void *p) { (void)irq; (void)v; (void)p; uart_xon = 1; }
static void on_xoff(struct avr_irq_t *irq, uint32_t v, void *p) { (void)irq; (void)v; (void)p; uart_xon = 0; }

static void push_line(const char *s)
{
    snprintf(lines[lines_head], sizeof lines[0], "%s", s);
    lines_head = (lines_head + 1) % NLINES;
    if (lines_head == lines_tail)
        lines_tail = (lines_tail + 1) % NLINES;
}

static void parse_byte(uint8_t b)
{
    sp.bytes++;
    if (sp.in_frame) {
        sp.f[sp.nf++] = b;
        if (sp.nf == (int)LK_FRAME_LEN) {
            sp.in_frame = 0;
            uint16_t seq = (uint16_t)(sp.f[1] | sp.f[2] << 8);
            if (lk_crc8(sp.f + 1, 8) != sp.f[9]) {
                sp.corrupt++;
                return;
            }
            if (sp.have_seq && seq != (uint16_t)(sp.seq + 1u))
                sp.lost += (uint16_t)(seq - sp.seq - 1u);
            sp.have_seq = 1;
            sp.seq = seq;
            sp.frames++;
            sp.r = (int16_t)(sp.f[3] | sp.f[4] << 8) / 1000.0;
            sp.y = (int16_t)(sp.f[5] | sp.f[6] << 8) / 1000.0;
            sp.u = (int16_t)(sp.f[7] | sp.f[8] << 8) / 1000.0;
        }
        return;
    }
    if (b == LK_FRAME_SYNC) {
        sp.in_frame = 1;
        sp.nf = 1;
        sp.f[0] = b;
        return;
    }
    if (b == '\n') {
        uint8_t tl = 0;
        sp.line[sp.nl] = 0;
        /* protocol 2: every line ends in "*HH"; the text is kept, a bad line is marked */
        if (sp.nl < 256 && lk_line_check(sp.line, (uint8_t)sp.nl, &tl)) {
            sp.line[tl] = 0;
        } else {
            sp.badlines++;
            memmove(sp.line + 4, sp.line, (size_t)sp.nl + 1u > sizeof sp.line - 4u ? sizeof sp.line - 4u : (size_t)sp.nl + 1u);
            memcpy(sp.line, "BAD ", 4);
            sp.line[sizeof sp.line - 1] = 0;
        }
        push_line(sp.line);
        sp.nl = 0;
    } else if (sp.nl < (int)sizeof sp.line - 1) {
        sp.line[sp.nl++] = (char)b;
    }
}

static void on_uart_out(struct avr_irq_t *irq, uint32_t v, void *p)
{
    (void)irq;
    (void)p;
    if (mode_pty) {
        size_t n = (outq_head + 1) % sizeof outq;
        if (n != outq_tail) { /* beyond 1 MB unread by the host: dropped, like a USB FIFO */
            outq[outq_head] = (uint8_t)v;
            outq_head = n;
        }
    } else {
        parse_byte((uint8_t)v);
    }
}

static void on_marker(struct avr_irq_t *irq, uint32_t v, void *p)
{
    (void)irq;
    (void)p;
    if (v && !mk.high) {
        mk.high = 1;
        mk.t0 = now_cycles();
        mk.nest_sum = 0;
    } else if (!v && mk.high) {
        uint64_t w = now_cycles() - mk.t0 - mk.nest_sum;
        mk.high = 0;
        if (!mk.count || w < mk.min)
            mk.min = w;
        if (w > mk.max)
            mk.max = w;
        mk.sum += w;
        mk.count++;
    }
}

/* a nested interrupt (UART, timer) inside the marked control step: its cycles are not the
 * controller's */
static void on_nested(struct avr_irq_t *irq, uint32_t v, void *p)
{
    (void)irq;
    (void)p;
    if (!mk.high)
        return;
    if (v) {
        if (mk.nested++ == 0)
            mk.nest_t0 = now_cycles();
    } else if (mk.nested > 0 && --mk.nested == 0) {
        mk.nest_sum += now_cycles() - mk.nest_t0;
    }
}

static void no_sleep(avr_t *a, avr_cycle_count_t how_long)
{
    (void)a;
    (void)how_long;
}

static int sim_setup(const char *elf)
{
    elf_firmware_t fw;
    uint32_t flags = 0;
    static const int nested_vectors[] = {11, 18, 19}; /* TIMER1_COMPA, USART_RX, USART_UDRE */
    size_t i;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) {
        fprintf(stderr, "lk_sim: cannot read ELF %s\n", elf);
        return 0;
    }
    strcpy(fw.mmcu, "atmega328p");
    fw.frequency = F_CPU;
    avr = avr_make_mcu_by_name(fw.mmcu);
    if (!avr) {
        fprintf(stderr, "lk_sim: simavr does not know atmega328p\n");
        return 0;
    }
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    avr->frequency = F_CPU;
    avr->vcc = avr->avcc = avr->aref = 5000;
    avr->log = 0;
    avr->sleep = no_sleep; /* never usleep to follow the wall clock: pty mode paces itself */

    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_xoff, NULL);
    adc_in = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), IOPORT_IRQ_PIN0),
                            on_marker, NULL);
    for (i = 0; i < sizeof nested_vectors / sizeof nested_vectors[0]; i++)
        avr_irq_register_notify(avr_get_interrupt_irq(avr, (uint8_t)nested_vectors[i]) +
                                    AVR_INT_IRQ_RUNNING,
                                on_nested, NULL);
    plant_cycles = (uint64_t)(plant.dt * F_CPU + 0.5);
    if (plant_cycles < 16)
        plant_cycles = 16;
    avr_cycle_timer_register(avr, plant_cycles, plant_tick, NULL);
    avr_cycle_timer_register(avr, BYTE_CYCLES, byte_pump, NULL);
    return 1;
}

static int step_sim(void)
{
    int st = avr_run(avr);
    if (st == cpu_Done || st == cpu_Crashed) {
        fprintf(stderr, "lk_sim: the MCU %s at cycle %llu (pc 0x%x)\n",
                st == cpu_Crashed ? "crashed" : "stopped", (unsigned long long)avr->cycle,
                (unsigned)avr->pc);
        return 0;
    }
    return 1;
}

/* ---------------------------------------------------------------- pty mode */
static volatile sig_atomic_t want_reset, want_quit;
static void on_usr1(int s) { (void)s; want_reset = 1; }
static void on_term(int s) { (void)s; want_quit = 1; }

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int run_pty(double speed)
{
    int master, slave;
    char name[128];
    struct termios tio;
    double w0;
    uint64_t c0;
    mode_pty = 1;
    if (openpty(&master, &slave, name, NULL, NULL) != 0) {
        perror("lk_sim: openpty");
        return 1;
    }
    tcgetattr(slave, &tio);
    cfmakeraw(&tio);
    cfsetispeed(&tio, B115200);
    cfsetospeed(&tio, B115200);
    tcsetattr(slave, TCSANOW, &tio); /* raw: the line discipline must not echo or translate */
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
    signal(SIGUSR1, on_usr1);
    signal(SIGTERM, on_term);
    signal(SIGINT, on_term);
    printf("PTY %s\n", name);
    fflush(stdout);
    w0 = wall();
    c0 = avr->cycle;
    while (!want_quit) {
        int i;
        uint8_t buf[4096];
        ssize_t n;
        double ahead;
        for (i = 0; i < 2000; i++)
            if (!step_sim())
                return 1;
        /* host -> MCU */
        while ((n = read(master, buf, sizeof buf)) > 0) {
            ssize_t k;
            for (k = 0; k < n; k++) {
                inq[inq_head] = buf[k];
                inq_head = (inq_head + 1) % sizeof inq;
            }
        }
        /* MCU -> host */
        while (outq_tail != outq_head) {
            size_t end = outq_head > outq_tail ? outq_head : sizeof outq;
            ssize_t m = write(master, outq + outq_tail, end - outq_tail);
            if (m <= 0)
                break;
            outq_tail = (outq_tail + (size_t)m) % sizeof outq;
        }
        if (want_reset) {
            want_reset = 0;
            avr_reset(avr);
            fprintf(stderr, "lk_sim: MCU reset at t = %.3f s\n", now_s());
        }
        /* real time (times speed): sleep while the simulation is ahead of the clock */
        ahead = (double)(avr->cycle - c0) / F_CPU / speed - (wall() - w0);
        if (ahead > 0.002)
            usleep((useconds_t)(ahead * 1e6));
    }
    close(slave);
    close(master);
    return 0;
}

/* ---------------------------------------------------------------- test mode */
static int npass, nfail;

static void check(int ok, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    printf("%s ", ok ? "ok  " : "FAIL");
    vprintf(fmt, ap);
    printf("\n");
    va_end(ap);
    if (ok)
        npass++;
    else
        nfail++;
}

static int run_until(double t)
{
    uint64_t end = (uint64_t)(t * F_CPU);
    while (avr->cycle < end)
        if (!step_sim())
            return 0;
    return 1;
}

static void send(const char *s)
{
    for (; *s; s++) {
        inq[inq_head] = (uint8_t)*s;
        inq_head = (inq_head + 1) % sizeof inq;
    }
}

/* "TEXT" -> "TEXT*HH\n" (protocol 2) */
static const char *with_crc(const char *text)
{
    static char b[160];
    uint8_t c = lk_crc8_str(text, (uint8_t)strlen(text));
    snprintf(b, sizeof b, "%s*%02X\n", text, (unsigned)c);
    return b;
}

static void send_cmd(const char *text) { send(with_crc(text)); }

/* Next line that starts with prefix (others are skipped), within timeout [s]; "" if none. */
static const char *wait_line(const char *prefix, double timeout)
{
    static char got[256];
    double end = now_s() + timeout;
    while (now_s() < end) {
        while (lines_tail != lines_head) {
            char *l = lines[lines_tail];
            lines_tail = (lines_tail + 1) % NLINES;
            if (strncmp(l, prefix, strlen(prefix)) == 0) {
                snprintf(got, sizeof got, "%s", l);
                return got;
            }
        }
        if (!run_until(now_s() + 0.0005))
            return "";
    }
    return "";
}

/* raw bytes (no checksum added), the next line */
static const char *cmd_raw(const char *bytes)
{
    lines_tail = lines_head; /* forget older lines */
    send(bytes);
    return wait_line("", 0.1);
}

/* a command with its checksum, the reply's text */
static const char *cmd(const char *line)
{
    return cmd_raw(with_crc(line));
}

static void upload(const char *type, const float *v, int n)
{
    char buf[128];
    int i = 0, k;
    while (i < n) {
        int len = snprintf(buf, sizeof buf, "P %d", i);
        /* hexadecimal floats (C99 %a): exact on the AVR, whose decimal strtod may miss by
         * one ulp (the COMMIT echo below would catch it) */
        for (k = 0; k < 5 && i < n; k++, i++)
            len += snprintf(buf + len, sizeof buf - (size_t)len, " %a", (double)v[i]);
        cmd(buf);
    }
    snprintf(buf, sizeof buf, "COMMIT %s", type);
    {
        const char *l = cmd(buf);
        char want[64];
        snprintf(want, sizeof want, "OK COMMIT %s n=%d crc=%04X", type, n,
                 (unsigned)lk_crc16_floats(v, (uint16_t)n));
        check(strcmp(l, want) == 0, "%s accepted, echo [%s], want [%s]", buf, l, want);
    }
}

static void metric(const char *name, double v, const char *unit)
{
    printf("METRIC %s %.6g %s\n", name, v, unit);
}

/* Cycles of the control step of one controller for 0.2 s (marker on PB0). With strict, the
 * 1 kHz period must never overrun; otherwise the overruns are reported (metric). */
static void measure_cycles(const char *name, const char *type, const float *v, int n,
                           int strict)
{
    char buf[64];
    long ovr0 = -1, ovr1 = -1;
    const char *st = strstr(cmd("STATUS?"), "ovr=");
    if (st)
        ovr0 = atol(st + 4);
    cmd("STOP");
    snprintf(buf, sizeof buf, "MODE %s", type);
    cmd(buf);
    upload(type, v, n);
    cmd("REF 1");
    memset(&mk, 0, sizeof mk);
    check(strcmp(cmd("START"), "OK START") == 0, "START %s", name);
    run_until(now_s() + 0.2);
    cmd("STOP");
    st = strstr(cmd("STATUS?"), "ovr=");
    if (st)
        ovr1 = atol(st + 4);
    if (strict) {
        check(ovr0 >= 0 && ovr1 == ovr0, "%s: no overrun of the 1 kHz period (%ld)", name,
              ovr1 - ovr0);
    } else {
        snprintf(buf, sizeof buf, "avr_overruns_%s", name);
        metric(buf, (double)(ovr1 - ovr0), "periods");
    }
    check(mk.count >= 150 && mk.max < 16000,
          "%s: %ld steps, %llu..%llu cycles, mean %.0f (budget 16000)", name, mk.count,
          (unsigned long long)mk.min, (unsigned long long)mk.max, (double)mk.sum / mk.count);
    snprintf(buf, sizeof buf, "avr_cycles_%s", name);
    metric(buf, (double)mk.max, "cycles");
}

static int run_test(double stream_s, long stack_end)
{
    /* controllers: PI of seed 001 3.2.2 (cancellation: Kp = 0.3335, Ti = 0.21 s; with a
     * filtered derivative Td = 20 ms, N = 10, h = 1 ms; conditional integration) */
    static const float pid[8] = {0.3335f, 0.000794047606f, 0.6f, 2.668f, 0, 0, 5, 1};
    /* SOS, two sections: seed 000 lead-lag (errata signs, K = 4.148568) and a low-pass */
    static const float sos2[14] = {2, 0.05f, 1, -1.885992f, 0.89715534f, -1.6411941f,
                                   0.6411941f, 1, 2, 1, -0.5f, 0.3f, 0, 5};
    /* RST degree 4: S = (1 - q^-1)(1 - 0.5 q^-1)^3, T = R(1) */
    static const float rst4[19] = {4, 4, 4, 2, -3, 1.5f, -0.2f, 0.05f, -2.5f, 2.25f, -0.875f,
                                   0.125f, 0.35f, 0, 0, 0, 0, 0, 5};
    /* SS n = 2 with an observer (Ad - L Cd stable) */
    static const float ss2[16] = {2, 0.9f, 0.1f, 0, 0.95f, 0, 0.05f, 1, 0, 0.5f, 0.2f, 0.01f,
                                  0.3f, 0.1f, 0, 5};
    /* the compile-time maxima, for the worst case: RST of degree 8 (S = (1 - 0.5 q^-1)^8)
     * and SS with n = 4 (observer Ad - L Cd triangular, eigenvalues 0.8 0.8 0.7 0.6) */
    static const float rst8[31] = {8, 8, 8, 1, -0.5f, 0.25f, -0.125f, 0.0625f, 0, 0, 0, 0,
                                   -4, 7, -7, 4.375f, -1.75f, 0.4375f, -0.0625f, 0.00390625f,
                                   0.6875f, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5};
    static const float ss4[36] = {4, 0.9f, 0.1f, 0, 0, 0, 0.8f, 0.1f, 0, 0, 0, 0.7f, 0.1f,
                                  0, 0, 0, 0.6f, 0, 0, 0, 0.05f, 1, 0, 0, 0, 0.5f, 0.2f,
                                  0.1f, 0.05f, 0.01f, 0.1f, 0, 0, 0, 0, 5};
    static const float unstable[8] = {0.3335f, 0.0008f, 1.5f, 2.668f, 0, 0, 5, 1};
    const char *l;
    double t_end, t_fault, y_end, ref = 1.0;
    long f0, frames;
    int i, ocr_after;
    uint64_t bytes0;

    l = wait_line("# labkit-fw", 0.1);
    check(strcmp(l, "# labkit-fw 2.0.0 proto=2 boot") == 0, "boot banner [%s]", l);
    l = cmd("VER?");
    check(strcmp(l, "OK VER fw=2.0.0 proto=2 target=avr rate=1000 adc=10,0,5 pwm=8,0,5 "
                    "baud=115200") == 0, "handshake [%s]", l);
    l = cmd("SELFTEST");
    check(strncmp(l, "OK SELFTEST pass", 16) == 0,
          "SELFTEST replays the header's golden vector on the AVR float library [%s]", l);
    l = cmd("STATUS?");
    check(strncmp(l, "OK STATUS state=IDLE", 20) == 0, "idle after boot [%s]", l);

    /* garbage, truncated and unknown commands: ERR, nothing acted on */
    l = cmd_raw("\x01\x02garb\xff\xfe" "age\n");
    check(strncmp(l, "ERR CRC", 7) == 0, "garbage bytes -> [%s]", l);
    l = cmd_raw("REF 1\n");
    check(strncmp(l, "ERR CRC", 7) == 0, "a command without its checksum -> [%s]", l);
    l = cmd("\x01\x02garb\xff\xfe" "age");
    check(strncmp(l, "ERR SYNTAX", 10) == 0, "non-printable bytes with a valid checksum -> [%s]", l);
    l = cmd("P 0");
    check(strncmp(l, "ERR SYNTAX", 10) == 0, "truncated P -> [%s]", l);
    l = cmd("STA");
    check(strncmp(l, "ERR UNKNOWN", 11) == 0, "truncated START -> [%s]", l);
    run_until(now_s() + 0.05);
    check(avr->data[OCR2B_ADDR] == 0 && strncmp(cmd("STATUS?"), "OK STATUS state=IDLE", 20) == 0,
          "no actuation after bad input (OCR2B = %u)", avr->data[OCR2B_ADDR]);

    /* unstable coefficients refused */
    cmd("MODE PID");
    for (i = 0; i < 8; i += 4) {
        char b[96];
        snprintf(b, sizeof b, "P %d %.9g %.9g %.9g %.9g", i, (double)unstable[i],
                 (double)unstable[i + 1], (double)unstable[i + 2], (double)unstable[i + 3]);
        cmd(b);
    }
    l = cmd("COMMIT PID");
    check(strcmp(l, "ERR BADCOEF unstable") == 0, "derivative pole 1.5 refused [%s]", l);

    /* single-bit flips of a P line and of REF (a subset of the bits, every 7th): the AVR
     * refuses each; what it holds afterwards is unchanged (STATUS coef, REF not acted on) */
    {
        char good[128], bad[128], st0[128];
        size_t n, bit;
        int refused = 0, tried = 0;
        upload("PID", pid, 8);
        snprintf(st0, sizeof st0, "%s", cmd("STATUS?"));
        snprintf(good, sizeof good, "%s", with_crc("P 0 9.5 0.5 0 0 0 0 5 1"));
        n = strlen(good);
        for (bit = 0; bit < 8 * n; bit += 7) {
            memcpy(bad, good, n + 1);
            bad[bit / 8] = (char)(bad[bit / 8] ^ (1 << (bit % 8)));
            l = cmd_raw(bad);
            if (strncmp(l, "ERR", 3) == 0 || l[0] == 0)
                refused++;
            cmd_raw("\n"); /* a line boundary for a flipped terminator */
            tried++;
        }
        l = cmd("COMMIT PID");
        check(strncmp(l, "ERR BADCOEF", 11) == 0, "nothing of the flipped P lines to commit [%s]", l);
        l = cmd("STATUS?");
        check(refused == tried && strcmp(l, st0) == 0,
              "%d of %d single-bit flips of a P line refused, the committed PI unchanged [%s]",
              refused, tried, l);
        snprintf(good, sizeof good, "%s", with_crc("REF 3.5"));
        n = strlen(good);
        refused = tried = 0;
        for (bit = 0; bit < 8 * n; bit++) {
            memcpy(bad, good, n + 1);
            bad[bit / 8] = (char)(bad[bit / 8] ^ (1 << (bit % 8)));
            l = cmd_raw(bad);
            cmd_raw("\n");
            refused += strncmp(l, "ERR", 3) == 0 || l[0] == 0;
            tried++;
        }
        check(refused == tried, "%d of %d single-bit flips of REF refused", refused, tried);
    }

    /* closed loop: PI on the simulated plant, step to 1 V, stream */
    upload("PID", pid, 8);
    cmd("WD 1000");
    cmd("REF 1");
    memset(&sp, 0, sizeof sp);
    lines_tail = lines_head;
    check(strcmp(cmd("START"), "OK START") == 0, "START");
    t_end = now_s() + stream_s;
    f0 = sp.frames;
    bytes0 = (uint64_t)sp.bytes;
    while (now_s() < t_end) {
        if (!run_until(now_s() + 0.2))
            break;
        send_cmd("PING"); /* keep-alive, interleaved with the stream */
    }
    frames = sp.frames - f0;
    y_end = sp.y;
    check(sp.lost == 0 && sp.corrupt == 0 && sp.badlines == 0 &&
              frames >= (long)(stream_s * 1000) - 2,
          "stream %.0f s at 1 kHz: %ld frames, %ld lost, %ld corrupt, %ld bad lines", stream_s,
          frames, sp.lost, sp.corrupt, sp.badlines);
    check(fabs(y_end - ref) < 0.02, "closed loop settles: y = %.3f V for r = %.3f V", y_end, ref);
    metric("stream_loss_frames", (double)sp.lost, "frames");
    metric("stream_link_utilisation", (double)((uint64_t)sp.bytes - bytes0) * 10.0 / (double)g_baud /
                                          stream_s, "fraction");
    lines_tail = lines_head;
    send_cmd("STATUS?");
    l = wait_line("OK STATUS", 0.1);
    check(strstr(l, "state=RUN") && strstr(l, "ovr=0"), "no overrun [%s]", l);

    /* watchdog: the host falls silent */
    cmd("WD 200");
    lines_tail = lines_head;
    t_fault = now_s();
    l = wait_line("# FAULT", 0.5);
    t_fault = now_s() - t_fault;
    run_until(now_s() + 0.002);
    ocr_after = avr->data[OCR2B_ADDR];
    check(strcmp(l, "# FAULT WATCHDOG") == 0 && t_fault < 0.21 && ocr_after == 0,
          "silent host -> safe after %.3f s (WD 200 ms), OCR2B = %d", t_fault, ocr_after);
    f0 = sp.frames;
    run_until(now_s() + 0.05);
    check(sp.frames == f0, "stream stopped in SAFE");
    l = cmd("START");
    check(strncmp(l, "ERR STATE", 9) == 0, "START refused in SAFE [%s]", l);
    check(strcmp(cmd("CLEAR"), "OK CLEAR") == 0, "CLEAR");

    /* cycles of one control step per controller type */
    cmd("WD 60000");
    measure_cycles("pid", "PID", pid, 8, 1);
    measure_cycles("sos2", "SOS", sos2, 14, 1);
    measure_cycles("rst4", "RST", rst4, 19, 1);
    measure_cycles("ss_observer", "SS", ss2, 16, 1);
    measure_cycles("rst8_max", "RST", rst8, 31, 1);
    /* n = 4: the step fits the budget, but with the 104 us conversion before it and the UART
     * interrupts during it a few periods overrun at 1 kHz (reported, see README) */
    measure_cycles("ss4_max", "SS", ss4, 36, 0);
    cmd("STOP");

    if (stack_end > 0) {
        long a = stack_end & 0xFFFF, margin = 0;
        while (a + margin <= (long)RAMEND_ADDR && avr->data[a + margin] == 0xC5)
            margin++;
        check(margin >= 96, "stack margin %ld bytes never touched (of %ld above .bss)", margin,
              (long)RAMEND_ADDR + 1 - a);
        metric("avr_stack_margin", (double)margin, "bytes");
    }
    printf("%d passed, %d failed\n", npass, nfail);
    return nfail != 0;
}

/* The fast link: the header's controller (committed at boot) streamed at --rate over --baud */
static int run_stream(double stream_s)
{
    char want[96], name[64];
    const char *l;
    double t_end;
    long f0, frames;
    uint64_t bytes0;
    l = wait_line("# labkit-fw", 0.1);
    check(strcmp(l, "# labkit-fw 2.0.0 proto=2 boot") == 0, "boot banner [%s]", l);
    l = cmd("VER?");
    snprintf(want, sizeof want, " rate=%.0f adc=10,0,5 pwm=8,0,5 baud=%ld", g_rate, g_baud);
    check(strstr(l, want) != NULL, "handshake states the link [%s]", l);
    cmd("STOP");
    cmd("WD 1000");
    cmd("REF 1");
    memset(&sp, 0, sizeof sp);
    lines_tail = lines_head;
    memset(&mk, 0, sizeof mk);
    l = cmd("START");
    check(strcmp(l, "OK START") == 0, "START the header's controller [%s]", l);
    t_end = now_s() + stream_s;
    f0 = sp.frames;
    bytes0 = (uint64_t)sp.bytes;
    while (now_s() < t_end) {
        if (!run_until(now_s() + 0.2))
            break;
        send_cmd("PING");
    }
    frames = sp.frames - f0;
    check(sp.lost == 0 && sp.corrupt == 0 && sp.badlines == 0 &&
              frames >= (long)(stream_s * g_rate) - 2,
          "stream %.0f s at %.0f Hz, %ld baud: %ld frames, %ld lost, %ld corrupt, %ld bad lines",
          stream_s, g_rate, g_baud, frames, sp.lost, sp.corrupt, sp.badlines);
    check(fabs(sp.y - 1.0) < 0.02, "closed loop settles: y = %.3f V for r = 1 V", sp.y);
    lines_tail = lines_head;
    send_cmd("STATUS?");
    l = wait_line("OK STATUS", 0.1);
    check(strstr(l, "state=RUN") && strstr(l, "ovr=0"), "no overrun [%s]", l);
    snprintf(name, sizeof name, "stream_loss_frames_%.0fkhz%s", g_rate / 1000.0, g_tag);
    metric(name, (double)sp.lost, "frames");
    /* the marked step of the header's controller (ADC code to PWM write) during the stream */
    snprintf(name, sizeof name, "avr_marked_cycles_%.0fkhz%s", g_rate / 1000.0, g_tag);
    metric(name, (double)mk.max, "cycles");
    snprintf(name, sizeof name, "stream_link_utilisation_%.0fkhz%s", g_rate / 1000.0, g_tag);
    metric(name, (double)((uint64_t)sp.bytes - bytes0) * 10.0 / (double)g_baud / stream_s,
           "fraction");
    cmd("STOP");
    printf("%d passed, %d failed\n", npass, nfail);
    return nfail != 0;
}

int main(int argc, char **argv)
{
    const char *elf, *mode;
    double speed = 1.0, stream_s = 10.0;
    long stack_end = 0;
    int i;
    if (argc < 3) {
        fprintf(stderr, "usage: lk_sim ELF pty|test|stream [--plant FILE] [--speed X] "
                        "[--stack-end HEX] [--stream-seconds S] [--rate HZ] [--baud B]\n");
        return 2;
    }
    elf = argv[1];
    mode = argv[2];
    plant_default();
    for (i = 3; i < argc; i++) {
        if (!strcmp(argv[i], "--plant") && i + 1 < argc) {
            if (!plant_load(argv[++i]))
                return 2;
        } else if (!strcmp(argv[i], "--speed") && i + 1 < argc) {
            speed = atof(argv[++i]);
        } else if (!strcmp(argv[i], "--stack-end") && i + 1 < argc) {
            stack_end = strtol(argv[++i], NULL, 16);
        } else if (!strcmp(argv[i], "--tag") && i + 1 < argc) {
            static char tag[32];
            snprintf(tag, sizeof tag, "_%s", argv[++i]);
            g_tag = tag;
        } else if (!strcmp(argv[i], "--rate") && i + 1 < argc) {
            g_rate = atof(argv[++i]);
        } else if (!strcmp(argv[i], "--baud") && i + 1 < argc) {
            g_baud = atol(argv[++i]);
        } else if (!strcmp(argv[i], "--stream-seconds") && i + 1 < argc) {
            stream_s = atof(argv[++i]);
        } else {
            fprintf(stderr, "lk_sim: unknown option %s\n", argv[i]);
            return 2;
        }
    }
    if (!(speed > 0)) {
        fprintf(stderr, "lk_sim: --speed must be > 0\n");
        return 2;
    }
    if (!sim_setup(elf))
        return 2;
    if (!strcmp(mode, "pty"))
        return run_pty(speed);
    if (!(g_rate > 0) || g_baud <= 0) {
        fprintf(stderr, "lk_sim: --rate and --baud must be > 0\n");
        return 2;
    }
    if (!strcmp(mode, "test"))
        return run_test(stream_s, stack_end);
    if (!strcmp(mode, "stream"))
        return run_stream(stream_s);
    fprintf(stderr, "lk_sim: unknown mode %s (pty, test or stream)\n", mode);
    return 2;
}
