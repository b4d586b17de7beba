/* Host tests of the fixed-point core firmware/core/lk_q15.c: the primitives (rounding shift,
 * saturation, Q31 conversion, multiply-accumulate), hand-checked steps, the refusals of
 * lk_q15_init, and the golden vectors of labkit.fixedpoint (tests/q15_golden.h) bit for bit;
 * on the same inputs the float32 step (lk_ctrl.c) against labkit.controllers.
 * Build: firmware/Makefile (target build/host/test_q15). */
#include <stdio.h>
#include <string.h>

#include "../core/lk_ctrl.h"
#include "../core/lk_q15.h"
#include "lk_test.h"
#include "q15_golden.h"

int lk_test_pass = 0, lk_test_fail = 0;

#define CHECK_I(a, b) CHECK((long)(a) == (long)(b), "%ld != %ld", (long)(a), (long)(b))

static void test_primitives(void)
{
    /* round half up: 3/2 -> 2, -3/2 -> -1, 5/4 -> 1, -5/4 -> -1, 7/4 -> 2 */
    CHECK_I(lk_q15_rshr(3, 1), 2);
    CHECK_I(lk_q15_rshr(-3, 1), -1);
    CHECK_I(lk_q15_rshr(5, 2), 1);
    CHECK_I(lk_q15_rshr(-5, 2), -1);
    CHECK_I(lk_q15_rshr(7, 2), 2);
    CHECK_I(lk_q15_rshr(-7, 2), -2);
    CHECK_I(lk_q15_rshr(0x40000000l, 30), 1);
    CHECK_I(lk_q15_rshr((int32_t)3 << 19, 20), 2);   /* 1.5 -> 2 through the 16-bit path */
    CHECK_I(lk_q15_rshr(-((int32_t)3 << 19), 20), -1); /* -1.5 -> -1 */
    CHECK_I(lk_q15_rshr(123, 0), 123);
    /* the fast paths of f = 15 and 16, at the ends of int32 */
    CHECK_I(lk_q15_rshr(INT32_MAX, 1), 1l << 30);
    CHECK_I(lk_q15_rshr(INT32_MIN, 1), -(1l << 30));
    CHECK_I(lk_q15_rshr(INT32_MAX, 2), 1l << 29);
    CHECK_I(lk_q15_rshr(INT32_MAX, 30), 2);
    CHECK_I(lk_q15_rshr(INT32_MAX, 16), 32768);
    CHECK_I(lk_q15_rshr(INT32_MIN, 16), -32768);
    CHECK_I(lk_q15_rshr(INT32_MAX, 15), 65536);
    CHECK_I(lk_q15_rshr(INT32_MIN, 15), -65536);
    CHECK_I(lk_q15_rshr(49152, 15), 2);
    CHECK_I(lk_q15_rshr(16384, 15), 1);
    CHECK_I(lk_q15_rshr(16383, 15), 0);
    CHECK_I(lk_q15_rshr(-16384, 15), 0);
    CHECK_I(lk_q15_rshr(-16385, 15), -1);
    {
        /* every shift against floor((acc + 2^(f-1)) / 2^f) in 64 bits, 20000 values each */
        uint32_t x = 12345u;
        unsigned k, bad = 0;
        uint8_t f;
        for (f = 1; f <= 30; f++)
            for (k = 0; k < 20000u; k++) {
                int32_t acc;
                x = x * 1664525u + 1013904223u;
                acc = (int32_t)x;
                if (lk_q15_rshr(acc, f) != (int32_t)(((int64_t)acc + ((int64_t)1 << (f - 1))) >> f))
                    bad++;
            }
        CHECK(bad == 0, "%u rounding shifts differ from the 64-bit formula", bad);
    }
    CHECK_I(lk_q15_sat16(40000), 32767);
    CHECK_I(lk_q15_sat16(-40000), -32768);
    CHECK_I(lk_q15_sat16(-5), -5);
    CHECK_I(lk_q15_add32(INT32_MAX, 1), INT32_MAX);
    CHECK_I(lk_q15_add32(INT32_MIN, -1), INT32_MIN);
    CHECK_I(lk_q15_add32(INT32_MAX, INT32_MIN), -1);
    CHECK_I(lk_q15_q31(1l << 29, 15), 1l << 30);     /* 0.5 (f + 15 = 30 bits) -> Q31 0.5 */
    CHECK_I(lk_q15_q31(0x40000000l, 14), INT32_MAX); /* 2.0 saturates */
    CHECK_I(lk_q15_q31(-0x40000000l, 14), INT32_MIN);
    CHECK_I(lk_q15_q31(3, 17), 2);                   /* right shift by 1, rounded */
    CHECK_I(lk_q15_mac(10, -32768, -32768), 10 + (1l << 30));
    CHECK_I(lk_q15_mac(0, -32768, 32767), -32768l * 32767);
    CHECK_I(lk_q15_from_code(512, 10), 16384);
    CHECK_I(lk_q15_to_duty(16384, 255), 128);
    CHECK_I(lk_q15_to_duty(32767, 255), 255);
    CHECK_I(lk_q15_to_duty(-5, 255), 0);
    CHECK_I(lk_q15_to_mv(16384, 5000), 2500);
    CHECK_I(lk_q15_to_mv(-16384, 5000), -2500);
}

static void test_steps(void)
{
    lk_q15 c;
    /* PI: kp = 0.5 (q 16384, f 15), ki = 0.25 (8192, f 15), no D; e = 0.25 (8192):
     * P = 4096; I' = q31(8192*8192 + 0, 15) = 2^26 * 2 = 2^27 -> rshr 16 = 2048; u = 6144 */
    int16_t pi[12] = {16384, 15, 8192, 15, 0, 0, 15, 0, 15, -32768, 32767, 0};
    int16_t sos[10] = {1, 16384, 0, 0, 15, -8192, 0, 15, -32768, 32767};
    CHECK(lk_q15_init(&c, LK_PID, pi, 12) == LK_COEF_OK, "PI init");
    CHECK_I(lk_q15_step(&c, 8192, 0), 6144);
    /* step 2: I = 2^27 + q31(8192 * (8192 + 8192), 15) = 2^27 + 2^28 -> 6144 + 4096 */
    CHECK_I(lk_q15_step(&c, 8192, 0), 10240);
    /* SOS, one section w = 0.5 x + 0.25 w1 (a1 = -0.25): x = 0.5 -> 0.25, 0.3125 */
    CHECK(lk_q15_init(&c, LK_SOS, sos, 10) == LK_COEF_OK, "SOS init");
    CHECK_I(lk_q15_step(&c, 16384, 0), 8192);
    CHECK_I(lk_q15_step(&c, 16384, 0), 10240);
    /* RST: deg R = 0 (R = 0.5), S = 1 - 0.5 q^-1, T = 1 (32767 / 2^15): u = T r - R y + 0.5 u1 */
    {
        int16_t v[11] = {0, 1, 0, 15, 15, 15, 16384, -16384, 32767, -32768, 32767};
        CHECK(lk_q15_init(&c, LK_RST, v, 11) == LK_COEF_OK, "RST init");
        CHECK_I(lk_q15_step(&c, 8192, 0), 8192);             /* 8192*32767/32768 -> 8192 */
        CHECK_I(lk_q15_step(&c, 8192, 0), 8192 + 4096);      /* + 0.5 u1 */
        CHECK_I(lk_q15_step(&c, 0, 16384), -8192 + 6144);    /* - 0.5 y + 0.5 u1 */
    }
    /* clamp and conditional integration: umax = 4096 holds the integrator */
    pi[10] = 4096;
    pi[11] = 1;
    CHECK(lk_q15_init(&c, LK_PID, pi, 12) == LK_COEF_OK, "PI aw=1 init");
    CHECK_I(lk_q15_step(&c, 8192, 0), 4096);
    CHECK(c.c.pid.I == 0, "integrator held while clamped (I = %ld)", (long)c.c.pid.I);
}

static void test_refusals(void)
{
    lk_q15 c;
    int16_t pi[12] = {16384, 15, 8192, 15, 0, 0, 15, 0, 15, 0, 32767, 0};
    int16_t sos[10] = {1, 16384, 0, 0, 15, -8192, 0, 15, -32768, 32767};
    CHECK(lk_q15_init(&c, LK_PID, pi, 11) == LK_COEF_SIZE, "11 words refused");
    pi[1] = 31;
    CHECK(lk_q15_init(&c, LK_PID, pi, 12) == LK_COEF_SIZE, "shift 31 refused");
    pi[1] = 15;
    pi[9] = 32767;
    CHECK(lk_q15_init(&c, LK_PID, pi, 12) == LK_COEF_CLAMP, "umin = umax refused");
    pi[9] = 0;
    pi[11] = 3;
    CHECK(lk_q15_init(&c, LK_PID, pi, 12) == LK_COEF_TYPE, "aw = 3 refused");
    sos[7] = 1;
    CHECK(lk_q15_init(&c, LK_SOS, sos, 10) == LK_COEF_SIZE, "sum shift 1 refused");
    sos[7] = 15;
    sos[5] = -32768;
    CHECK(lk_q15_init(&c, LK_SOS, sos, 10) == LK_COEF_SIZE, "a1 = -32768 refused");
    sos[5] = 0;
    sos[1] = sos[2] = sos[3] = 32767;
    CHECK(lk_q15_init(&c, LK_SOS, sos, 10) == LK_COEF_SIZE, "L1 rule: sum |b| >= 2^16 refused");
    sos[0] = 5;
    CHECK(lk_q15_init(&c, LK_SOS, sos, 10) == LK_COEF_SIZE, "5 sections refused");
    CHECK(lk_q15_init(&c, 7, sos, 10) == LK_COEF_TYPE, "unknown type refused");
}

static void test_golden(void)
{
    unsigned i, k;
    for (i = 0; i < Q15_GOLDEN_N; i++) {
        const q15_golden *g = &q15_golden_cases[i];
        lk_q15 c;
        unsigned bad = 0, first = 0;
        CHECK(lk_q15_init(&c, g->type, g->w, g->nw) == LK_COEF_OK, "%s: vector accepted",
              g->name);
        for (k = 0; k < g->n; k++)
            if (lk_q15_step(&c, g->r[k], g->y[k]) != g->u[k] && !bad++)
                first = k;
        CHECK(bad == 0, "%s: %u of %u samples differ from labkit.fixedpoint (first k=%u)",
              g->name, bad, (unsigned)g->n, first);
        printf("q15 golden %-12s %u samples bit-exact: %s\n", g->name, (unsigned)g->n,
               bad ? "NO" : "yes");
        {
            /* the float32 step of the same controller against labkit.controllers */
            lk_ctrl fc;
            uint8_t f;
            unsigned fbad = 0;
            CHECK(lk_ctrl_init(&fc, g->type, g->fv, g->nfv) == LK_COEF_OK, "%s: float vector",
                  g->name);
            for (k = 0; k < g->n; k++) {
                float u = lk_ctrl_step(&fc, g->r[k] * (Q15G_Y_FS / 32768.0f),
                                       g->y[k] * (Q15G_Y_FS / 32768.0f), &f);
                if (!(u == g->uf[k]) || (memcmp(&u, &g->uf[k], sizeof u) && !(u == 0.0f)))
                    fbad++;
            }
            CHECK(fbad == 0, "%s: %u float32 samples differ from labkit.controllers", g->name,
                  fbad);
        }
    }
}

int main(void)
{
    test_primitives();
    test_steps();
    test_refusals();
    test_golden();
    printf("%d passed, %d failed\n", lk_test_pass, lk_test_fail);
    return lk_test_fail != 0;
}
