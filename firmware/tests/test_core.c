/* Host unit tests of firmware/core: controllers (hand-checked steps with exact binary
 * fractions), stability tests, CRC-8 and frames, the TX scheduler, and the device (command
 * handler, watchdog, faults, stream). Golden vectors exported by labkit are replayed by
 * test_golden.c. Build: see firmware/Makefile (-std=c99 -Wall -Wextra -Werror -ffp-contract=off).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "../core/lk_ctrl.h"
#include "../core/lk_dev.h"
#include "../core/lk_link.h"
#include "lk_test.h"

int lk_test_pass = 0, lk_test_fail = 0;
int test_golden(void); /* test_golden.c */

/* ------------------------------------------------------------------ controllers ---- */
static void run3(lk_ctrl *c, float r, const float *y, float *u)
{
    uint8_t f;
    int k;
    for (k = 0; k < 3; k++)
        u[k] = lk_ctrl_step(c, r, y[k], &f);
}

static void test_pid(void)
{
    lk_ctrl c;
    float u[3], y0[3] = {0, 0, 0};
    /* PI, no anti-windup: u = 1.5, 2.5, 3.5 (Tustin integral: ki*(e + e1)) */
    float v1[8] = {1, 0.5f, 0, 0, 0, -10, 10, 0};
    float v2[8] = {1, 0.5f, 0, 0, 0, -10, 2, 1};
    float v3[8] = {1, 0.5f, 0, 0, 0.5f, -10, 2, 2};
    float v4[8] = {0, 0, 0.5f, 2, 0, -10, 10, 0};
    float yd[3] = {0, 1, 1}, yb[3] = {5, 5, 5};
    CHECK(lk_ctrl_init(&c, LK_PID, v1, 8) == LK_COEF_OK, "PI init");
    run3(&c, 1, y0, u);
    CHECK_F(u[0], 1.5f);
    CHECK_F(u[1], 2.5f);
    CHECK_F(u[2], 3.5f);
    /* conditional integration: the integrator holds at 0.5 while clamped at 2 */
    CHECK(lk_ctrl_init(&c, LK_PID, v2, 8) == LK_COEF_OK, "PI aw=1 init");
    run3(&c, 1, y0, u);
    CHECK_F(u[0], 1.5f);
    CHECK_F(u[1], 2.0f);
    CHECK_F(u[2], 2.0f);
    CHECK_F(c.c.pid.I, 0.5f);
    /* back-calculation kb = 0.5: I = 0.5, 1.25, 1.625 */
    CHECK(lk_ctrl_init(&c, LK_PID, v3, 8) == LK_COEF_OK, "PI aw=2 init");
    run3(&c, 1, y0, u);
    CHECK_F(u[1], 2.0f);
    CHECK_F(c.c.pid.I, 1.625f);
    /* derivative on the measurement: D = ad*D - bd*(y - y1): 0, -2, -1 */
    CHECK(lk_ctrl_init(&c, LK_PID, v4, 8) == LK_COEF_OK, "D init");
    run3(&c, 0, yd, u);
    CHECK_F(u[0], 0.0f);
    CHECK_F(u[1], -2.0f);
    CHECK_F(u[2], -1.0f);
    /* bumpless start: y1 := y at the first step */
    lk_ctrl_reset(&c);
    run3(&c, 0, yb, u);
    CHECK_F(u[0], 0.0f);
    /* refusals */
    v4[2] = 1.0f;
    CHECK(lk_ctrl_init(&c, LK_PID, v4, 8) == LK_COEF_UNSTABLE, "ad = 1 refused");
    v4[2] = 0.5f;
    v4[5] = 10;
    CHECK(lk_ctrl_init(&c, LK_PID, v4, 8) == LK_COEF_CLAMP, "umin = umax refused");
    v4[5] = -10;
    v4[7] = 3;
    CHECK(lk_ctrl_init(&c, LK_PID, v4, 8) == LK_COEF_TYPE, "aw = 3 refused");
    v4[7] = 0;
    CHECK(lk_ctrl_init(&c, LK_PID, v4, 7) == LK_COEF_SIZE, "7 values refused");
    v4[0] = NAN;
    CHECK(lk_ctrl_init(&c, LK_PID, v4, 8) == LK_COEF_NOTFINITE, "NaN refused");
}

static void test_sos(void)
{
    lk_ctrl c;
    float u[3], y0[3] = {0, 0, 0};
    /* one integrator section, g = 2: u = 2, 4, 6 */
    float v1[9] = {1, 2, 1, 0, 0, -1, 0, -100, 100};
    /* + a second section 0.5 (pure gain): u = 1, 2, 3 */
    float v2[14] = {2, 2, 1, 0, 0, -1, 0, 0.5f, 0, 0, 0, 0, -100, 100};
    /* integrator with a pole at 0.5: (z - 1)(z - 0.5) = z^2 - 1.5 z + 0.5 */
    float v3[9] = {1, 1, 1, 0, 0, -1.5f, 0.5f, -1, 1};
    CHECK(lk_ctrl_init(&c, LK_SOS, v1, 9) == LK_COEF_OK, "SOS1 init");
    run3(&c, 1, y0, u);
    CHECK_F(u[0], 2.0f);
    CHECK_F(u[1], 4.0f);
    CHECK_F(u[2], 6.0f);
    CHECK(lk_ctrl_init(&c, LK_SOS, v2, 14) == LK_COEF_OK, "SOS2 init");
    run3(&c, 1, y0, u);
    CHECK_F(u[0], 1.0f);
    CHECK_F(u[2], 3.0f);
    CHECK(lk_ctrl_init(&c, LK_SOS, v3, 9) == LK_COEF_OK, "integrator + 0.5 accepted");
    v3[5] = -2.5f; v3[6] = 1.5f; /* roots 1 and 1.5 */
    CHECK(lk_ctrl_init(&c, LK_SOS, v3, 9) == LK_COEF_UNSTABLE, "pole 1.5 refused");
    v3[5] = -2.0f; v3[6] = 1.0f; /* double integrator */
    CHECK(lk_ctrl_init(&c, LK_SOS, v3, 9) == LK_COEF_UNSTABLE, "double root at 1 refused");
    v3[5] = 0.0f; v3[6] = 1.0f; /* poles +-j on the circle */
    CHECK(lk_ctrl_init(&c, LK_SOS, v3, 9) == LK_COEF_UNSTABLE, "poles +-j refused");
    v3[0] = 5;
    CHECK(lk_ctrl_init(&c, LK_SOS, v3, 9) == LK_COEF_SIZE, "n = 5 refused");
    CHECK(lk_ctrl_vector_len(LK_SOS, v2, 14) == 14, "SOS len");
}

static void test_rst(void)
{
    lk_ctrl c;
    float u[3], yq[3] = {0.25f, 0.25f, 0.25f};
    uint8_t f;
    /* R = 1, S = 1 - q^-1, T = 1: u = r - y + u(k-1) = 0.75, 1.5, then clamped at 2 */
    float v1[10] = {0, 1, 0, 1, -1, 1, -10, 2};
    /* delay: R = 0, S = 1, T = q^-1: u(k) = r(k-1) */
    float v2[9] = {0, 0, 1, 0, 0, 1, -10, 10};
    CHECK(lk_ctrl_init(&c, LK_RST, v1, 8) == LK_COEF_OK, "RST init");
    run3(&c, 1, yq, u);
    CHECK_F(u[0], 0.75f);
    CHECK_F(u[1], 1.5f);
    CHECK_F(u[2], 2.0f);
    /* the clamped u enters the history: next is 2 + 0.75 -> clamped 2, not 3.0 */
    CHECK_F(lk_ctrl_step(&c, 1, 0.25f, &f), 2.0f);
    CHECK_F(c.c.rst.uh[0], 2.0f);
    CHECK(lk_ctrl_init(&c, LK_RST, v2, 8) == LK_COEF_OK, "RST delay init");
    CHECK_F(lk_ctrl_step(&c, 1, 0, &f), 0.0f);
    CHECK_F(lk_ctrl_step(&c, 2, 0, &f), 1.0f);
    CHECK_F(lk_ctrl_step(&c, 3, 0, &f), 2.0f);
    /* S = 1 - 2.1 q^-1 + 1.1 q^-2: roots 1 and 1.1 */
    {
        float v3[10] = {0, 2, 0, 1, -2.1f, 1.1f, 1, -10, 10};
        CHECK(lk_ctrl_init(&c, LK_RST, v3, 9) == LK_COEF_UNSTABLE, "S root 1.1 refused");
        v3[4] = -1.5f; v3[5] = 0.5f;
        CHECK(lk_ctrl_init(&c, LK_RST, v3, 9) == LK_COEF_OK, "S = (1-q^-1)(1-0.5q^-1) ok");
        CHECK(lk_ctrl_init(&c, LK_RST, v3, 10) == LK_COEF_SIZE, "RST wrong size refused");
    }
}

static void test_ss(void)
{
    lk_ctrl c;
    float u[3], y0[3] = {0, 0, 0};
    /* n = 1: Ad 0.5, Bd 1, Cd 1, K 0.25, ki 0.125, L 0.25: u = 0, 0.125, 0.21875 */
    float v1[9] = {1, 0.5f, 1, 1, 0.25f, 0.125f, 0.25f, -10, 10};
    /* n = 2: double integrator observed with L = (0.5, 0.1): det = z^2 - 1.5 z + 0.6 */
    float v2[16] = {2, 1, 1, 0, 1, 0, 1, 1, 0, 0, 0, 0, 0.5f, 0.1f, -1, 1};
    CHECK(lk_ctrl_init(&c, LK_SS, v1, 9) == LK_COEF_OK, "SS1 init");
    run3(&c, 1, y0, u);
    CHECK_F(u[0], 0.0f);
    CHECK_F(u[1], 0.125f);
    CHECK_F(u[2], 0.21875f);
    CHECK_F(c.c.ss.xh[0], 0.25f);
    CHECK_F(c.c.ss.z, 3.0f);
    v1[6] = -1.0f; /* Ad - L Cd = 1.5 */
    CHECK(lk_ctrl_init(&c, LK_SS, v1, 9) == LK_COEF_UNSTABLE, "observer 1.5 refused");
    CHECK(lk_ctrl_init(&c, LK_SS, v2, 16) == LK_COEF_OK, "SS2 init");
    v2[12] = 0; v2[13] = 0; /* (z - 1)^2 */
    CHECK(lk_ctrl_init(&c, LK_SS, v2, 16) == LK_COEF_UNSTABLE, "observer (z-1)^2 refused");
    /* conditional integration: clamped with (v - u) ki (r - y) > 0 holds z */
    {
        float v3[9] = {1, 0.5f, 1, 1, 0, 4, 0.25f, -1, 1};
        uint8_t f;
        CHECK(lk_ctrl_init(&c, LK_SS, v3, 9) == LK_COEF_OK, "SS3 init");
        lk_ctrl_step(&c, 1, 0, &f); /* v = 0: z = 1 */
        lk_ctrl_step(&c, 1, 0, &f); /* v = 4 > 1: hold z */
        CHECK_F(c.c.ss.z, 1.0f);
        /* inverting actuator (ki < 0): v = -4 < -1 pushes further, hold z too */
        v3[5] = -4;
        CHECK(lk_ctrl_init(&c, LK_SS, v3, 9) == LK_COEF_OK, "SS3 ki < 0 init");
        lk_ctrl_step(&c, 1, 0, &f); /* v = 0: z = 1 */
        lk_ctrl_step(&c, 1, 0, &f); /* v = -4 < -1: hold z */
        CHECK_F(c.c.ss.z, 1.0f);
    }
}

static void test_stability(void)
{
    float a1[3] = {1, -1.5f, 0.56f}, a2[3] = {1, -2.5f, 1}, a3[4] = {1, -1.5f, 0.75f, -0.125f};
    float a4[3] = {1, 0.9f, -0.22f}, cp[3];
    float M[4] = {0.5f, 1, -0.1f, 1};
    CHECK(lk_schur_stable(a1, 2), "(z-.7)(z-.8)");
    CHECK(!lk_schur_stable(a2, 2), "(z-2)(z-.5)");
    CHECK(lk_schur_stable(a3, 3), "(z-.5)^3");
    CHECK(!lk_schur_stable(a4, 2), "(z+1.1)(z-.2)");
    lk_charpoly(M, 2, cp);
    CHECK(fabsf(cp[1] + 1.5f) < 1e-6f && fabsf(cp[2] - 0.6f) < 1e-6f, "charpoly %g %g",
          (double)cp[1], (double)cp[2]);
}

static void test_guard(void)
{
    lk_ctrl c;
    uint8_t f = 0;
    float v1[8] = {3e38f, 0, 0, 0, 0, -10, 10, 0};
    float v2[9] = {1, 3e38f, 1, 0, 0, 0, 0, -10, 10};
    CHECK(lk_ctrl_init(&c, LK_PID, v1, 8) == LK_COEF_OK, "PID init");
    CHECK_F(lk_ctrl_step(&c, 10, 0, &f), 0.0f);
    CHECK(f == 1, "PID guard fired");
    CHECK(lk_ctrl_init(&c, LK_SOS, v2, 9) == LK_COEF_OK, "SOS init");
    CHECK_F(lk_ctrl_step(&c, 10, 0, &f), 0.0f);
    CHECK(f == 1, "SOS guard fired");
    CHECK_F(c.c.sos.s1[0], 0.0f);
}

/* ------------------------------------------------------------------ link ----------- */
static void test_link(void)
{
    uint8_t f[LK_FRAME_LEN], tl = 0;
    lk_tx t;
    int k, b, seen_line = 0, bad = 0;
    float one = 1.0f;
    CHECK(lk_crc8((const uint8_t *)"123456789", 9) == 0xF4, "CRC-8/0x07 check value");
    CHECK(lk_crc16((const uint8_t *)"123456789", 9) == 0x29B1, "CRC-16/CCITT-FALSE check value");
    /* 1.0f = 0x3F800000, bytes LSB first: 00 00 80 3F */
    {
        const uint8_t b1[4] = {0x00, 0x80 - 0x80, 0x80, 0x3F};
        CHECK(lk_crc16_floats(&one, 1) == lk_crc16(b1, 4), "float CRC over LE bytes");
    }
    /* the line checksum (values of the Python reference, labkit.protocol.crc8) */
    CHECK(lk_crc8_str("PING", 4) == 0x1F && lk_crc8_str("START", 5) == 0x98, "line CRC-8");
    CHECK(lk_line_check("PING*1F", 7, &tl) && tl == 4, "PING*1F holds");
    CHECK(!lk_line_check("PING*1E", 7, &tl), "wrong checksum refused");
    CHECK(!lk_line_check("PING*1f", 7, &tl), "lower-case hex refused (one spelling)");
    CHECK(!lk_line_check("PING", 4, &tl) && !lk_line_check("*", 1, &tl) &&
              !lk_line_check("PING*1F ", 8, &tl), "no checksum at the end");
    lk_frame_encode(f, 0x1234, 1.5f, -0.25f, 40.0f);
    CHECK(f[0] == 0xA5 && f[1] == 0x34 && f[2] == 0x12, "frame head, 16-bit seq LE");
    CHECK(f[3] == (1500 & 0xFF) && f[4] == (1500 >> 8), "r LE");
    CHECK((int16_t)(f[5] | (f[6] << 8)) == -250, "y LE negative");
    CHECK((int16_t)(f[7] | (f[8] << 8)) == 32767, "u saturates");
    CHECK(f[9] == lk_crc8(f + 1, 8), "frame crc");
    CHECK(lk_millivolts(0.0015f) == 2 && lk_millivolts(-0.0015f) == -2, "mV rounding");
    /* the AVR's integer millivolts (lk_link.h) are the float conversions of the same codes
     * (5 V and 1.1 V ADC references, 5 V and 13 V PWM: both Uno benches), for every code */
    {
        uint8_t g[LK_FRAME_LEN];
        int code, bad_adc = 0, bad_pwm = 0, ties = 0;
        const uint32_t m5 = LK_DUTY_MV_MUL(5000u, 255u), m13 = LK_DUTY_MV_MUL(13000u, 255u);
        for (code = 0; code < 1024; code++) {
            bad_adc += LK_CODE_MV(code, 5000u, 10) != lk_millivolts((float)code * (5.0f / 1024.0f));
            /* 1.1 V: the integer one is the exact rounding; the float one may differ only at
             * exact half-millivolt values (code * 1100 / 1024 = n + 0.5) */
            if ((code * 1100) % 1024 == 512)
                ties++;
            else
                bad_adc += LK_CODE_MV(code, 1100u, 10) != lk_millivolts((float)code * (1.1f / 1024.0f));
        }
        for (code = 0; code < 256; code++) {
            bad_pwm += LK_DUTY_MV(code, m5) != lk_millivolts((float)code * (5.0f / 255.0f));
            bad_pwm += LK_DUTY_MV(code, m13) != lk_millivolts((float)code * (13.0f / 255.0f));
        }
        CHECK(bad_adc == 0 && ties == 4, "ADC code -> mV by one integer multiply (%d differ)", bad_adc);
        CHECK(bad_pwm == 0, "PWM duty -> mV by one integer multiply (%d differ)", bad_pwm);
        lk_frame_encode_mv(g, 0x1234, 1500, -250, 32767);
        CHECK(memcmp(f, g, LK_FRAME_LEN) == 0, "integer frame == float frame");
    }
    /* scheduler: a line queued while frames flow is sent whole, between frames */
    lk_tx_init(&t);
    lk_tx_put_frame(&t, f);
    lk_tx_put_line(&t, "OK PING\n", 8);
    lk_tx_put_frame(&t, f);
    for (k = 0; k < (int)LK_FRAME_LEN; k++)
        bad |= lk_tx_next(&t) != f[k];
    CHECK(!bad, "first frame whole");
    b = lk_tx_next(&t);
    CHECK(b == 0xA5, "frames first, got %d", b);
    for (k = 1; k < (int)LK_FRAME_LEN; k++)
        lk_tx_next(&t);
    for (k = 0; k < 8; k++) {
        b = lk_tx_next(&t);
        if (b == '\n')
            seen_line = 1;
    }
    CHECK(seen_line, "line follows");
    CHECK(lk_tx_next(&t) == -1, "then idle");
    /* the frame ring refuses (and counts) a frame that does not fit */
    lk_tx_init(&t);
    for (k = 0; k < 20; k++)
        lk_tx_put_frame(&t, f);
    CHECK(t.dropped == 20 - (LK_TXQ_FRAME - 1) / LK_FRAME_LEN, "dropped %u", (unsigned)t.dropped);
}

/* ------------------------------------------------------------------ device --------- */
static char outbuf[65536];
static size_t outn;
static lk_dev dev;

static void host_kick(void *arg)
{
    int b;
    (void)arg;
    while ((b = lk_tx_next(&dev.tx)) >= 0)
        if (outn < sizeof outbuf - 1)
            outbuf[outn++] = (char)b;
}

/* Send raw bytes, return the ASCII reply (frames skipped) without its checksum, or
 * "<BAD CHECKSUM ...>" when the reply's own checksum does not hold. */
static const char *raw(const char *s, size_t len)
{
    static char line[256];
    size_t i, n = 0;
    uint8_t tl = 0;
    outn = 0;
    for (i = 0; i < len; i++)
        lk_dev_rx(&dev, (uint8_t)s[i]);
    for (i = 0; i < outn; i++) {
        if ((uint8_t)outbuf[i] == 0xA5) {
            i += LK_FRAME_LEN - 1u;
            continue;
        }
        if (outbuf[i] == '\n')
            break;
        if (n < sizeof line - 1)
            line[n++] = outbuf[i];
    }
    line[n] = '\0';
    if (!lk_line_check(line, (uint8_t)n, &tl)) {
        static char bad[300];
        snprintf(bad, sizeof bad, "<BAD CHECKSUM %s>", line);
        return bad;
    }
    line[tl] = '\0';
    return line;
}

/* the line s ("TEXT\n" or "TEXT\r\n") with its checksum: "TEXT*HH\n" */
static const char *with_crc(const char *s)
{
    static char b[256];
    static const char hx[] = "0123456789ABCDEF";
    size_t n = strcspn(s, "\r\n");
    uint8_t c = lk_crc8_str(s, (uint8_t)n);
    memcpy(b, s, n);
    b[n] = '*';
    b[n + 1] = hx[c >> 4];
    b[n + 2] = hx[c & 15];
    snprintf(b + n + 3, sizeof b - n - 3, "%s", s + n);
    return b;
}

/* Send a command line with its checksum, return the reply. */
static const char *cmd(const char *s)
{
    const char *l = with_crc(s);
    return raw(l, strlen(l));
}

/* one control period: the timer tick, then the step */
static float tstep(float y)
{
    lk_dev_tick(&dev);
    return lk_dev_step(&dev, y);
}

static const lk_board host_board = {"host", 1000, "10,0,5", "8,0,5", 0.0f, 5.0f, 0.0f, 115200ul};

static unsigned seq16(const char *f)
{
    return (unsigned)(uint8_t)f[1] | (unsigned)(uint8_t)f[2] << 8;
}

static int frames_in(const char *buf, size_t n, int *lost, int *crcbad, unsigned *lastseq)
{
    size_t i;
    int nf = 0;
    for (i = 0; i + LK_FRAME_LEN <= n; i++) {
        if ((uint8_t)buf[i] != 0xA5)
            continue;
        if (lk_crc8((const uint8_t *)buf + i + 1, 8) != (uint8_t)buf[i + 9]) {
            (*crcbad)++;
            continue;
        }
        if (nf && seq16(buf + i) != ((*lastseq + 1u) & 0xFFFFu))
            (*lost)++;
        *lastseq = seq16(buf + i);
        nf++;
        i += LK_FRAME_LEN - 1u;
    }
    return nf;
}

static void test_device(void)
{
    float pid[8] = {1, 0.5f, 0, 0, 0, 0, 5, 1};
    const lk_defaults defs = {LK_PID, pid, 8, 0, 0, 0, 0, 0};
    char line[128];
    int k, lost = 0, crcbad = 0;
    unsigned last = 0;
    float u;
    char want[128];
    lk_dev_init(&dev, &host_board, &defs, host_kick, 0);
    outn = 0;
    lk_dev_boot(&dev);
    outbuf[outn] = 0;
    CHECK_STR(outbuf, with_crc("# labkit-fw 2.0.0 proto=2 boot\n"));
    CHECK_STR(cmd("VER?\n"), "OK VER fw=2.0.0 proto=2 target=host rate=1000 adc=10,0,5 pwm=8,0,5 baud=115200");
    /* a bare VER? (no checksum) is the one line answered without one: read-only */
    CHECK_STR(raw("VER?\n", 5), "OK VER fw=2.0.0 proto=2 target=host rate=1000 adc=10,0,5 pwm=8,0,5 baud=115200");
    snprintf(want, sizeof want,
             "OK STATUS state=IDLE mode=PID fault=NONE wd=1000 seq=0 ovr=0 coef=PID n=8 crc=%04X",
             (unsigned)lk_crc16_floats(pid, 8));
    CHECK_STR(cmd("STATUS?\r\n"), want);
    CHECK_STR(cmd("PING\n"), "OK PING");
    /* protocol 2: a line without its checksum, or with a wrong one, is refused */
    CHECK_STR(raw("PING\n", 5), "ERR CRC bad or missing checksum (TEXT*HH, HH = CRC-8 of TEXT)");
    CHECK_STR(raw("REF 2*00\n", 9), "ERR CRC bad or missing checksum (TEXT*HH, HH = CRC-8 of TEXT)");
    CHECK(dev.ref == 0.0f, "REF with a wrong checksum not acted on");
    CHECK_STR(raw("START\n", 6), "ERR CRC bad or missing checksum (TEXT*HH, HH = CRC-8 of TEXT)");
    CHECK(dev.state == LK_IDLE, "START without a checksum not acted on");
    /* garbage, truncated and malformed commands: ERR and nothing acted on */
    CHECK_STR(cmd("\x01\xA5zz\n"), "ERR SYNTAX non-printable byte");
    CHECK_STR(cmd("FOO 1\n"), "ERR UNKNOWN unknown command");
    CHECK_STR(cmd("REF\n"), "ERR SYNTAX one argument expected");
    CHECK_STR(cmd("REF 1.5x\n"), "ERR SYNTAX value is not a number");
    CHECK_STR(cmd("REF nan\n"), "ERR RANGE value is not finite");
    CHECK_STR(cmd("U 1e999\n"), "ERR RANGE value is not finite");
    /* hexadecimal floats: exact; more than a float32's 24 bits, or out of range: refused */
    CHECK_STR(cmd("U 0x1ffffffp+0\n"), "ERR SYNTAX value is not a number");
    CHECK_STR(cmd("U 0x1.fffffffp+0\n"), "ERR SYNTAX value is not a number");
    CHECK_STR(cmd("U 0x1p+128\n"), "ERR SYNTAX value is not a number");
    CHECK_STR(cmd("U 0x1.8p-149\n"), "ERR SYNTAX value is not a number"); /* 1.5 x 2^-149 */
    CHECK_STR(cmd("U 0x1.8p\n"), "ERR SYNTAX value is not a number");
    CHECK_STR(cmd("U 0x1.8p+0\n"), "OK U");
    CHECK(dev.uopen == 1.5f, "U 0x1.8p+0 = 1.5");
    CHECK_STR(cmd("U -0x1.a04f44p-11\n"), "OK U");
    CHECK(dev.uopen == 0.0f, "clamped to the actuator range");
    CHECK_STR(cmd("REF -0x1.a04f44p-11\n"), "OK REF");
    CHECK(dev.ref == -0.000794047606f, "REF exact float32 %.9g", (double)dev.ref);
    CHECK_STR(cmd("REF 0x1p-149\n"), "OK REF");
    CHECK(dev.ref > 0.0f && dev.ref * 0.5f == 0.0f, "the smallest subnormal, exactly");
    CHECK_STR(cmd("REF 0\n"), "OK REF");
    CHECK_STR(cmd("WD 10\n"), "ERR RANGE watchdog time must be 50..60000 ms");
    CHECK_STR(cmd("P 63 1 2\n"), "ERR RANGE index outside the 64-value buffer");
    /* the index is range-checked before any arithmetic: no signed overflow, no write
     * outside the buffer (the host's long and the AVR's 32-bit long) */
    CHECK_STR(cmd("P 9223372036854775807 1\n"), "ERR RANGE index outside the 64-value buffer");
    CHECK_STR(cmd("P 2147483647 1\n"), "ERR RANGE index outside the 64-value buffer");
    CHECK_STR(cmd("P -9223372036854775808 1\n"), "ERR RANGE index outside the 64-value buffer");
    CHECK_STR(cmd("P 64 1\n"), "ERR RANGE index outside the 64-value buffer");
    CHECK(dev.shadow_len == 0, "nothing written");
    /* a NUL byte: the line is refused (ERR CRC), even with a valid checksum before it */
    {
        const char *wd = with_crc("WD 777\n");
        char nul[64];
        size_t n = strlen(wd) - 1; /* without the '\n' */
        memcpy(nul, wd, n);
        memcpy(nul + n, "\0junk\n", 6);
        CHECK_STR(raw(nul, n + 6), "ERR CRC bad or missing checksum (TEXT*HH, HH = CRC-8 of TEXT)");
        CHECK(dev.wd_ms == 1000u, "WD with a NUL not acted on (wd %u)", (unsigned)dev.wd_ms);
        CHECK_STR(cmd("PING\n"), "OK PING"); /* the next line is received normally */
    }
    /* ABORT forgets a partial upload: a link cut after P leaves nothing the next upload
     * trips on (here 16 stale values, then an 8-value PID) */
    CHECK_STR(cmd("P 0 1 0.5 0 0 0 0 5 1 1 1\n"), "OK P 0 10");
    CHECK_STR(cmd("P 10 1 1 1 1 1 1\n"), "OK P 10 6");
    CHECK_STR(cmd("ABORT\n"), "OK ABORT");
    CHECK(dev.shadow_len == 0, "shadow extent cleared by ABORT");
    CHECK_STR(cmd("P 0 1 0.5 0 0 0 0 5 1\n"), "OK P 0 8");
    CHECK(strncmp(cmd("COMMIT PID\n"), "OK COMMIT PID n=8 crc=", 22) == 0,
          "the 8-value PID after ABORT commits");
    CHECK_STR(cmd("ABORT 1\n"), "ERR SYNTAX no arguments expected");
    CHECK_STR(cmd("MODE FAST\n"), "ERR SYNTAX usage: MODE OPEN|PID|SOS|RST|SS");
    CHECK_STR(cmd("\n"), "ERR SYNTAX empty line");
    memset(line, 'A', 100);
    line[100] = '\n';
    line[101] = 0;
    CHECK_STR(cmd(line), "ERR TOOLONG line longer than 96 characters");
    memset(line, ' ', 92);
    memcpy(line + 88, "PING", 4);
    line[92] = '\n';
    line[93] = 0;
    CHECK(strlen(with_crc(line)) == 96, "96 characters");
    CHECK_STR(cmd(line), "OK PING"); /* exactly 96 characters with "*HH" and the '\n' */
    CHECK_STR(cmd("STATUS?\n"), want);
    /* unstable coefficients refused; the active controller is unchanged */
    CHECK_STR(cmd("P 0 1 0.5 1.0 0 0 0 5 1\n"), "OK P 0 8");
    CHECK_STR(cmd("COMMIT PID\n"), "ERR BADCOEF unstable");
    CHECK(dev.slot[dev.active].c.pid.ad == 0.0f, "old PID kept");
    CHECK_STR(cmd("P 0 1 0.5 0 0\n"), "OK P 0 4");
    CHECK_STR(cmd("COMMIT PID\n"), "ERR BADCOEF wrong size");
    CHECK_STR(cmd("P 0 1 2 1 0 0 -1 0 -1 1 5\n"), "OK P 0 10");
    CHECK_STR(cmd("COMMIT SOS\n"), "ERR BADCOEF wrong size");
    /* a hole below the extent (slots 0..6 not written since the last COMMIT): stale values */
    CHECK_STR(cmd("P 7 -1 1\n"), "OK P 7 2");
    CHECK_STR(cmd("COMMIT SOS\n"), "ERR BADCOEF values missing");
    CHECK_STR(cmd("P 0 1 2 1 0 0 -1 0\n"), "OK P 0 7");
    CHECK_STR(cmd("P 7 -1 1\n"), "OK P 7 2");
    {
        /* the echo: n and the CRC-16 of exactly the values written */
        const float sos[9] = {1, 2, 1, 0, 0, -1, 0, -1, 1};
        snprintf(want, sizeof want, "OK COMMIT SOS n=9 crc=%04X",
                 (unsigned)lk_crc16_floats(sos, 9));
        CHECK_STR(cmd("COMMIT SOS\n"), want);
    }
    CHECK_STR(cmd("START\n"), "ERR STATE no PID coefficients: P + COMMIT first");
    CHECK_STR(cmd("MODE SOS\n"), "OK MODE SOS");
    CHECK_STR(cmd("REF 1\n"), "OK REF");
    CHECK_STR(cmd("START\n"), "OK START");
    CHECK_STR(cmd("MODE PID\n"), "ERR STATE MODE only in IDLE");
    CHECK_STR(cmd("COMMIT PID\n"), "ERR STATE COMMIT of another type while RUN");
    /* stream: integrator g = 2 on e = 1 - 0.5 -> u = 1, 2, 3, ... clamped to 1 (umax) */
    outn = 0;
    for (k = 0; k < 300; k++) {
        u = tstep(0.5f);
        lk_dev_post(&dev, u);
    }
    CHECK(frames_in(outbuf, outn, &lost, &crcbad, &last) == 300, "300 frames");
    CHECK(lost == 0 && crcbad == 0, "lost %d crc %d", lost, crcbad);
    CHECK((int16_t)((uint8_t)outbuf[7] | ((uint8_t)outbuf[8] << 8)) == 1000, "u of frame 0 = 1 V");
    CHECK(seq16(outbuf) == 0 && last == 299, "16-bit seq from 0 at START: %u", last);
    /* a run-time update: COMMIT while RUN stages it (the running controller unchanged),
     * SWAP with the echo's crc uses it from the next sample */
    CHECK_STR(cmd("P 0 1 0.5 1 0 0 -1 0 -1 1\n"), "OK P 0 9");
    {
        const float sos2[9] = {1, 0.5f, 1, 0, 0, -1, 0, -1, 1};
        char sw[32];
        unsigned crc = lk_crc16_floats(sos2, 9);
        snprintf(want, sizeof want, "OK COMMIT SOS n=9 crc=%04X", crc);
        CHECK_STR(cmd("COMMIT SOS\n"), want);
        CHECK(dev.staged && dev.slot[dev.active].c.sos.g == 2.0f, "staged; g = 2 still runs");
        snprintf(sw, sizeof sw, "SWAP %04X\n", (crc + 1u) & 0xFFFFu);
        CHECK_STR(cmd(sw), "ERR STATE no staged update with that crc: COMMIT while RUN first");
        CHECK_STR(cmd("SWAP 12g4\n"), "ERR SYNTAX usage: SWAP XXXX (the COMMIT echo's crc)");
        snprintf(sw, sizeof sw, "SWAP %04X\n", crc);
        snprintf(want, sizeof want, "OK SWAP %04X", crc);
        CHECK_STR(cmd(sw), want);
        CHECK_STR(cmd(sw), want); /* idempotent: a resend after a lost reply */
    }
    u = tstep(0.5f);
    CHECK_F(u, 0.25f);
    lk_dev_post(&dev, u);
    /* a skipped period (overrun): the next frame's seq jumps by 2 (the host counts one lost
     * frame) and STATUS counts the overrun */
    lk_dev_tick(&dev);
    lk_dev_overrun(&dev);
    outn = 0;
    lk_dev_post(&dev, tstep(0.5f));
    CHECK(outn == LK_FRAME_LEN && (uint8_t)outbuf[0] == 0xA5 && seq16(outbuf) == 302,
          "seq after a skipped period %u", seq16(outbuf));
    /* watchdog: default 1000 ms = 1000 ticks at 1 kHz without a valid command */
    CHECK_STR(cmd("WD 100\n"), "OK WD 100");
    for (k = 0; k < 100; k++)
        lk_dev_post(&dev, tstep(0.5f));
    CHECK(dev.state == LK_RUN, "still running after 100 ticks");
    cmd("BOGUS\n"); /* an invalid command does not feed the watchdog */
    u = tstep(0.5f);
    CHECK(dev.state == LK_SAFE && dev.fault == LK_FAULT_WATCHDOG, "watchdog tripped");
    CHECK_F(u, 0.0f);
    outn = 0;
    lk_dev_poll(&dev);
    outbuf[outn] = 0;
    CHECK_STR(outbuf, with_crc("# FAULT WATCHDOG\n"));
    {
        const float sos[9] = {1, 0.5f, 1, 0, 0, -1, 0, -1, 1};
        unsigned c = lk_crc16_floats(sos, 9);
        snprintf(want, sizeof want,
                 "OK STATUS state=SAFE mode=SOS fault=WATCHDOG wd=100 seq=403 ovr=1 coef=SOS n=9 crc=%04X", c);
        CHECK_STR(cmd("STATUS?\n"), want);
        CHECK_STR(cmd("START\n"), "ERR STATE in SAFE: CLEAR the fault first");
        CHECK_STR(cmd("CLEAR\n"), "OK CLEAR");
        snprintf(want, sizeof want,
                 "OK STATUS state=IDLE mode=SOS fault=NONE wd=100 seq=403 ovr=1 coef=SOS n=9 crc=%04X", c);
        CHECK_STR(cmd("STATUS?\n"), want);
    }
    /* the NaN guard: a huge gain overflows to Inf -> SAFE, fault NAN */
    CHECK_STR(cmd("P 0 1 3e38 1 0 0 -1 0 -1 1\n"), "OK P 0 9");
    CHECK(strncmp(cmd("COMMIT SOS\n"), "OK COMMIT SOS n=9", 17) == 0, "commit 3e38");
    CHECK_STR(cmd("REF 4\n"), "OK REF");
    CHECK_STR(cmd("START\n"), "OK START");
    u = tstep(0.0f);
    CHECK(dev.state == LK_SAFE && dev.fault == LK_FAULT_NAN, "NaN guard -> SAFE");
    CHECK_F(u, 0.0f);
    outn = 0;
    lk_dev_poll(&dev);
    outbuf[outn] = 0;
    CHECK_STR(outbuf, with_crc("# FAULT NAN\n"));
    CHECK_STR(cmd("CLEAR\n"), "OK CLEAR");
    /* OPEN mode: U is clamped to the actuator range */
    CHECK_STR(cmd("MODE OPEN\n"), "OK MODE OPEN");
    CHECK_STR(cmd("U 7\n"), "OK U");
    CHECK_STR(cmd("START\n"), "OK START");
    CHECK_F(tstep(0.0f), 5.0f);
    CHECK_STR(cmd("STOP\n"), "OK STOP");
    CHECK_F(tstep(0.0f), 0.0f);
    /* a controller whose own clamp is wider than the board's range: the board clamps (a
     * controller within the range is not clamped twice: slot_inside) */
    CHECK_STR(cmd("MODE PID\n"), "OK MODE PID");
    CHECK_STR(cmd("P 0 2 0 0 0 0 -10 10 1\n"), "OK P 0 8");
    CHECK(strncmp(cmd("COMMIT PID\n"), "OK COMMIT PID n=8", 17) == 0, "commit P = 2, -10..10");
    CHECK(!dev.slot_inside[dev.active], "clamp -10..10 is wider than the board's 0..5");
    CHECK_STR(cmd("START\n"), "OK START");
    CHECK_F(tstep(0.0f), 5.0f);  /* 2 * 4 = 8 -> the board's 5 */
    CHECK_F(tstep(4.5f), 0.0f);  /* 2 * (4 - 4.5) = -1 -> the board's 0 */
    CHECK_STR(cmd("STOP\n"), "OK STOP");
    CHECK_STR(cmd("P 0 2 0 0 0 0 0 5 1\n"), "OK P 0 8");
    CHECK(strncmp(cmd("COMMIT PID\n"), "OK COMMIT PID n=8", 17) == 0, "commit P = 2, 0..5");
    CHECK(dev.slot_inside[dev.active], "clamp 0..5 within the board's range");
    CHECK_STR(cmd("START\n"), "OK START");
    CHECK_F(tstep(3.0f), 2.0f);
    CHECK_STR(cmd("STOP\n"), "OK STOP");
    CHECK_STR(cmd("SELFTEST\n"), "ERR SELFTEST no valid controller and golden vector in labkit_params.h");
}

/* Every single-bit flip of every bit of a command line (its checksum and '\n' included):
 * the line is refused, or what the device holds afterwards is exactly what was sent. */
static void test_bit_flips(void)
{
    static const float pid[8] = {0.333499998f, 0.000794047606f, 0.600000024f, 2.66799998f,
                                 0.0f, 0.0f, 5.0f, 1.0f};
    static const float dflt[8] = {1, 0.5f, 0, 0, 0, 0, 5, 1};
    const lk_defaults defs = {LK_PID, dflt, 8, 0, 0, 0, 0, 0};
    static const char *const lines[] = {
        "P 0 0.333499998 0.000794047606 0.600000024 2.66799998 0 0 5 1\n",
        "COMMIT PID\n", "REF 1.5\n", "U 2.5\n", "WD 500\n"};
    uint16_t want_crc = lk_crc16_floats(pid, 8);
    unsigned li, bit, flips = 0, refused = 0, exact = 0, wrong = 0, bits = 0;
    char buf[128];
    for (li = 0; li < sizeof lines / sizeof lines[0]; li++) {
        const char *good = with_crc(lines[li]);
        size_t n = strlen(good);
        char saved[128];
        memcpy(saved, good, n + 1);
        bits += 8u * (unsigned)n;
        for (bit = 0; bit < 8u * n; bit++) {
            const char *rep;
            int acted;
            memcpy(buf, saved, n + 1);
            buf[bit / 8] = (char)(buf[bit / 8] ^ (1 << (bit % 8)));
            lk_dev_init(&dev, &host_board, &defs, host_kick, 0);
            if (li == 1) /* COMMIT: the vector is uploaded intact first */
                cmd(lines[0]);
            rep = raw(buf, n);
            if (li == 0) /* P: then the (intact) COMMIT */
                rep = cmd("COMMIT PID\n");
            else
                raw("\n", 1); /* the next line boundary, for a flipped terminator */
            flips++;
            if (li <= 1) {
                acted = dev.slot_crc[dev.active] != lk_crc16_floats(dflt, 8);
                if (acted && dev.slot_crc[dev.active] == want_crc && dev.slot_n[dev.active] == 8 &&
                    dev.slot[dev.active].type == LK_PID && dev.slot[dev.active].c.pid.kp == pid[0])
                    exact++;
                else if (acted)
                    wrong++;
                else
                    refused++;
            } else {
                float got = li == 2 ? dev.ref : li == 3 ? dev.uopen : (float)dev.wd_ms;
                float sent = li == 2 ? 1.5f : li == 3 ? 2.5f : 500.0f;
                float before = li == 4 ? 1000.0f : 0.0f;
                if (got == sent)
                    exact++;
                else if (got == before)
                    refused++;
                else
                    wrong++;
            }
            (void)rep;
        }
    }
    printf("bit flips: %u single-bit flips of P, COMMIT, REF, U, WD lines: %u refused, "
           "%u committed exactly, %u wrong\n", flips, refused, exact, wrong);
    CHECK(wrong == 0 && flips == bits && refused + exact == flips,
          "%u flips changed what the device holds", wrong);
    /* and the intact lines are acted on (the test can see a change) */
    lk_dev_init(&dev, &host_board, &defs, host_kick, 0);
    cmd(lines[0]);
    CHECK(strncmp(cmd(lines[1]), "OK COMMIT PID n=8 crc=", 22) == 0 &&
              dev.slot_crc[dev.active] == want_crc, "intact P + COMMIT commit the vector");
    CHECK_STR(cmd(lines[2]), "OK REF");
    CHECK(dev.ref == 1.5f, "intact REF");
}

int main(void)
{
    int golden;
    test_pid();
    test_sos();
    test_rst();
    test_ss();
    test_stability();
    test_guard();
    test_link();
    test_device();
    test_bit_flips();
    golden = test_golden();
    printf("core: %d checks, golden vectors: %d\n", lk_test_pass + lk_test_fail, golden);
    printf("%d passed, %d failed\n", lk_test_pass, lk_test_fail);
    return lk_test_fail != 0;
}
