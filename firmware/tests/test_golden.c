/* Golden vectors: replay every header that labkit exported (tests/golden/NAME.h, listed in the
 * generated golden_table.h) through the C core and compare bit for bit with the u that the
 * float32 reference labkit.controllers computed; then the same through the device's
 * SELFTEST command. */
#include <stdio.h>
#include <string.h>

#include "../core/lk_ctrl.h"
#include "../core/lk_dev.h"
#include "lk_test.h"

typedef struct {
    const lk_defaults *d;
    const char *name;
} golden_entry;

#include "golden_table.h" /* extern declarations + GOLDEN_TABLE initialiser */

static const golden_entry table[] = {GOLDEN_TABLE {0, 0}}; /* ends with a sentinel */

static lk_dev gdev;
static char gout[256];
static size_t gn;

static void gkick(void *arg)
{
    int b;
    (void)arg;
    while ((b = lk_tx_next(&gdev.tx)) >= 0)
        if (gn < sizeof gout - 1)
            gout[gn++] = (char)b;
}

int test_golden(void)
{
    static const lk_board board = {"host", 1000, "10,0,5", "8,0,5", 0.0f, 5.0f, 0.0f, 115200ul};
    size_t i;
    int samples = 0;
    for (i = 0; table[i].d; i++) {
        const lk_defaults *g = table[i].d;
        lk_ctrl c;
        uint16_t k, bad = 0, first_bad = 0;
        uint8_t f;
        char want[64];
        CHECK(lk_ctrl_init(&c, g->type, g->params, g->nparams) == LK_COEF_OK,
              "%s: the exported vector validates", table[i].name);
        for (k = 0; k < g->gn; k++) {
            float u = lk_ctrl_step(&c, g->gr[k], g->gy[k], &f);
            uint32_t a, b;
            memcpy(&a, &u, 4);
            memcpy(&b, &g->gu[k], 4);
            if (!(u == g->gu[k]) || (a != b && !(u == 0.0f))) {
                if (!bad)
                    first_bad = k;
                bad++;
            }
        }
        samples += g->gn;
        CHECK(bad == 0, "%s: %u of %u samples differ from labkit.controllers (first k=%u)",
              table[i].name, bad, g->gn, first_bad);
        lk_dev_init(&gdev, &board, g, gkick, 0);
        gn = 0;
        snprintf(want, sizeof want, "SELFTEST*%02X", (unsigned)lk_crc8_str("SELFTEST", 8));
        lk_dev_command(&gdev, want);
        gout[gn] = 0;
        {
            char text[40];
            int n = snprintf(text, sizeof text, "OK SELFTEST pass n=%u", g->gn);
            snprintf(want, sizeof want, "%s*%02X\n", text,
                     (unsigned)lk_crc8_str(text, (uint8_t)n));
        }
        CHECK_STR(gout, want);
        printf("golden %-16s %2u samples bit-exact: %s\n", table[i].name, g->gn,
               bad ? "NO" : "yes");
    }
    CHECK(i >= 4, "at least one golden header per controller type (found %u)", (unsigned)i);
    return samples;
}
