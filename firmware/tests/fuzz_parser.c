/* A bounded, seeded fuzz of the command parser and handler (lk_dev_rx, lk_dev_command),
 * built with AddressSanitizer and UBSan (make -C firmware test): a fixed number of lines,
 * mutated from valid commands (extreme integers, long hex floats, NUL and 0xA5 bytes, lost
 * or doubled terminators, truncations), most of them with a valid checksum so that they
 * reach the parser behind the CRC check; control periods (with NaN and Inf measurements)
 * interleaved. A sanitizer finding aborts the program (no summary line: a failure).
 * Invariants checked after every line: every reply line carries its own checksum, exactly
 * one reply per line received, the state, mode, fault and shadow extent stay in range.
 *
 * Usage: fuzz_parser [N_LINES [SEED]]   (default 100000 lines, seed 1)
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lk_dev.h"
#include "lk_test.h"

int lk_test_pass, lk_test_fail;

static lk_dev dev;
static char txline[512];
static size_t txn;
static unsigned long replies, unsolicited, bad_reply_crc, overlong_reply;

static uint64_t rng_state;

static uint32_t rnd(void)
{ /* xorshift64*: the same sequence on every host for a seed */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (uint32_t)((rng_state * 0x2545F4914F6CDD1Dull) >> 32);
}

static uint32_t below(uint32_t n) { return rnd() % n; }

/* the TX side: split the bytes into frames and lines, check every line */
static void on_line(void)
{
    uint8_t tl = 0;
    if (txn > 0 && txline[0] == '#')
        unsolicited++;
    else
        replies++;
    if (txn >= LK_REPLY_MAX)
        overlong_reply++;
    if (!lk_line_check(txline, (uint8_t)(txn < 255 ? txn : 255), &tl))
        bad_reply_crc++;
    txn = 0;
}

static void drain(void *arg)
{
    static int in_frame;
    int b;
    (void)arg;
    while ((b = lk_tx_next(&dev.tx)) >= 0) {
        if (in_frame) {
            in_frame--;
            continue;
        }
        if (b == 0xA5 && txn == 0) {
            in_frame = LK_FRAME_LEN - 1;
            continue;
        }
        if (b == '\n') {
            on_line();
            continue;
        }
        if (txn < sizeof txline - 1)
            txline[txn++] = (char)b;
    }
}

static const char *const words[] = {
    "P", "P", "P", "COMMIT", "MODE", "REF", "U", "WD", "START", "STOP", "CLEAR", "ABORT",
    "PING", "STATUS?", "VER?", "SELFTEST", "FOO",
};
static const char *const args[] = {
    "0", "1", "7", "8", "63", "64", "65", "-1", "9223372036854775807", "-9223372036854775808",
    "2147483647", "2147483648", "-2147483648", "4294967295", "99999999999999999999999",
    "0x1.558106p-2", "-0x1.0624dep-9", "0x1.fffffep+127", "0x1p-149", "0x1p-150",
    "0x1.0000001p0", "0x.p1", "0xp", "0x1p99999", "1e999", "-1e-999", "nan", "inf", "1.5",
    "-0", "0x0p+0", "PID", "SOS", "RST", "SS", "OPEN", "50", "60000", "49", "60001", "",
    "4", "3", "2", "0.5", "0.999", "-0.999", "1", "5", "-5", "1e38", "-3.4e38",
};

static size_t add(char *b, size_t n, size_t cap, const char *s)
{
    while (*s && n < cap)
        b[n++] = *s++;
    return n;
}

/* one command text (no checksum, no terminator) into b; returns its length */
static size_t make_text(char *b, size_t cap)
{
    size_t n = 0;
    unsigned k, na = below(12);
    n = add(b, n, cap, words[below(sizeof words / sizeof words[0])]);
    for (k = 0; k < na; k++) {
        n = add(b, n, cap, below(8) ? " " : "  ");
        n = add(b, n, cap, args[below(sizeof args / sizeof args[0])]);
    }
    /* mutations: flips, bytes (NUL, 0xA5, '*', '\r', '\n'), truncation */
    if (n && below(3) == 0) {
        unsigned m = 1 + below(4);
        while (m--) {
            size_t at = below((uint32_t)n);
            switch (below(6)) {
            case 0: b[at] = (char)(b[at] ^ (1u << below(8))); break;
            case 1: b[at] = '\0'; break;
            case 2: b[at] = (char)0xA5; break;
            case 3: b[at] = '*'; break;
            case 4: b[at] = (char)below(256); break;
            default: n = at; break;
            }
            if (!n)
                break;
        }
    }
    return n;
}

static void feed(const char *b, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++)
        lk_dev_rx(&dev, (uint8_t)b[i]);
}

int main(int argc, char **argv)
{
    static const float pid[8] = {1, 0.5f, 0, 0, 0, 0, 5, 1};
    static const float gr[2] = {1, 1}, gy[2] = {0, 0}, gu[2] = {1.5f, 2.5f};
    static const lk_defaults defs = {LK_PID, pid, 8, gr, gy, gu, 2, 0};
    static const lk_board board = {"host", 1000, "10,0,5", "8,0,5", 0.0f, 5.0f, 0.0f, 115200ul};
    unsigned long nlines = argc > 1 ? strtoul(argv[1], 0, 10) : 100000ul;
    unsigned long seed = argc > 2 ? strtoul(argv[2], 0, 10) : 1ul;
    unsigned long line, terminators = 0, steps = 0, out_of_range = 0, bad_u = 0;
    static const char hx[] = "0123456789ABCDEF";
    rng_state = 0x9E3779B97F4A7C15ull ^ (uint64_t)seed;
    lk_dev_init(&dev, &board, &defs, drain, 0);
    for (line = 0; line < nlines; line++) {
        char b[160];
        size_t n = make_text(b, 120), i;
        uint8_t c;
        if (below(5)) { /* most lines carry a valid checksum: they reach the parser */
            c = lk_crc8_str(b, (uint8_t)(n < 255 ? n : 255));
            b[n++] = '*';
            b[n++] = hx[c >> 4];
            b[n++] = hx[c & 15u];
        }
        if (below(10) == 0)
            b[n++] = '\r';
        if (below(40) != 0) /* now and then a lost terminator: two lines run together */
            b[n++] = '\n';
        feed(b, n);
        for (i = 0; i < n; i++)
            terminators += b[i] == '\n';
        /* a few control periods, measurements including NaN and Inf */
        {
            unsigned k, nk = below(4);
            for (k = 0; k < nk; k++) {
                float y = below(50) == 0 ? NAN : below(50) == 0 ? INFINITY
                          : (float)below(5001) / 1000.0f;
                float u;
                lk_dev_tick(&dev);
                u = lk_dev_step(&dev, y);
                if (!(u >= board.umin && u <= board.umax))
                    bad_u++;
                lk_dev_post(&dev, u);
                lk_dev_poll(&dev);
                steps++;
            }
        }
        if (dev.state > LK_SAFE || dev.mode >= LK_NTYPES || dev.fault > LK_FAULT_NAN ||
            dev.shadow_len > LK_SHADOW_N || dev.len >= LK_LINE_MAX || dev.active > 1u)
            out_of_range++;
    }
    feed("\n", 1); /* end a line left open by a lost terminator */
    terminators++;
    drain(0);
    CHECK(bad_reply_crc == 0, "%lu reply lines without a valid checksum", bad_reply_crc);
    CHECK(overlong_reply == 0, "%lu reply lines longer than the reply buffer", overlong_reply);
    CHECK(replies == terminators, "%lu replies to %lu lines (one reply per line)", replies,
          terminators);
    CHECK(out_of_range == 0, "%lu times a state, mode, fault or index out of range",
          out_of_range);
    CHECK(bad_u == 0, "%lu outputs outside the actuator range", bad_u);
    printf("fuzz: %lu lines (seed %lu), %lu control periods, %lu replies, %lu unsolicited "
           "lines, 0 sanitizer findings\n", nlines, seed, steps, replies, unsolicited);
    printf("%d passed, %d failed\n", lk_test_pass, lk_test_fail);
    return lk_test_fail != 0;
}
