/* labkit firmware core: frames, CRC-8 and the transmit scheduler (see lk_link.h). */
#include "lk_link.h"

uint8_t lk_crc8(const uint8_t *p, uint8_t n)
{
    uint8_t crc = 0x00, i, b;
    for (i = 0; i < n; i++) {
        crc = (uint8_t)((crc ^ p[i]) & 0xFFu);
        for (b = 0; b < 8; b++)
            crc = (uint8_t)(((crc & 0x80u) ? ((unsigned)crc << 1) ^ 0x07u : ((unsigned)crc << 1)) & 0xFFu);
    }
    return crc;
}

uint8_t lk_crc8_str(const char *s, uint8_t n)
{
    return lk_crc8((const uint8_t *)s, n);
}

static uint16_t crc16_byte(uint16_t crc, uint8_t b)
{
    uint8_t k;
    crc = (uint16_t)((crc ^ ((uint16_t)(b & 0xFFu) << 8)) & 0xFFFFu);
    for (k = 0; k < 8; k++)
        crc = (uint16_t)(((crc & 0x8000u) ? (((unsigned)crc << 1) ^ 0x1021u) : ((unsigned)crc << 1)) & 0xFFFFu);
    return crc;
}

uint16_t lk_crc16(const uint8_t *p, uint16_t n)
{
    uint16_t crc = 0xFFFFu, i;
    for (i = 0; i < n; i++)
        crc = crc16_byte(crc, p[i]);
    return crc;
}

uint16_t lk_crc16_floats(const float *v, uint16_t n)
{
    union {
        float f;
        uint32_t u;
    } b;
    uint16_t crc = 0xFFFFu, i;
    uint8_t k;
    for (i = 0; i < n; i++) {
        b.f = v[i];
        for (k = 0; k < 32; k += 8)
            crc = crc16_byte(crc, (uint8_t)((b.u >> k) & 0xFFu));
    }
    return crc;
}

static int hexval(char c)
{
    if (c >= '0' && c <= '9')
        return c - '0';
    if (c >= 'A' && c <= 'F')
        return c - 'A' + 10;
    return -1; /* upper case only: one spelling per checksum */
}

int lk_line_check(const char *line, uint8_t len, uint8_t *textlen)
{
    int hi, lo;
    if (len < 3 || line[len - 3] != '*')
        return 0;
    hi = hexval(line[len - 2]);
    lo = hexval(line[len - 1]);
    if (hi < 0 || lo < 0)
        return 0;
    if (lk_crc8_str(line, (uint8_t)(len - 3u)) != (uint8_t)(hi * 16 + lo))
        return 0;
    *textlen = (uint8_t)(len - 3u);
    return 1;
}

int16_t lk_millivolts(float v)
{
    float x = v * 1000.0f;
    if (!(x == x))
        return 0;
    if (x >= 32767.0f)
        return 32767;
    if (x <= -32768.0f)
        return -32768;
    return (int16_t)(x >= 0.0f ? x + 0.5f : x - 0.5f);
}

static void put16(uint8_t *p, int16_t v)
{
    uint16_t u = (uint16_t)v;
    p[0] = (uint8_t)(u & 0xFFu);
    p[1] = (uint8_t)(u >> 8);
}

void lk_frame_encode(uint8_t out[LK_FRAME_LEN], uint16_t seq, float r, float y, float u)
{
    out[0] = LK_FRAME_SYNC;
    out[1] = (uint8_t)(seq & 0xFFu);
    out[2] = (uint8_t)((seq >> 8) & 0xFFu);
    put16(out + 3, lk_millivolts(r));
    put16(out + 5, lk_millivolts(y));
    put16(out + 7, lk_millivolts(u));
    out[9] = lk_crc8(out + 1, 8);
}

void lk_tx_init(lk_tx *t)
{
    t->fhead = t->ftail = t->lhead = t->ltail = 0;
    t->cur = 0;
    t->left = 0;
    t->dropped = 0;
}

#define FMASK ((uint8_t)(LK_TXQ_FRAME - 1u))
#define LMASK ((uint8_t)(LK_TXQ_LINE - 1u))

int lk_tx_put_frame(lk_tx *t, const uint8_t f[LK_FRAME_LEN])
{
    uint8_t h = t->fhead, used = (uint8_t)((h - t->ftail) & FMASK), i;
    if ((uint16_t)used + LK_FRAME_LEN > LK_TXQ_FRAME - 1u) {
        t->dropped++;
        return 0;
    }
    for (i = 0; i < LK_FRAME_LEN; i++)
        t->fq[(uint8_t)(h + i) & FMASK] = f[i];
    t->fhead = (uint8_t)(h + LK_FRAME_LEN) & FMASK; /* publish the whole frame at once */
    return 1;
}

uint8_t lk_tx_line_space(const lk_tx *t)
{
    return (uint8_t)(LK_TXQ_LINE - 1u - ((uint8_t)(t->lhead - t->ltail) & LMASK));
}

int lk_tx_put_line(lk_tx *t, const char *s, uint8_t n)
{
    uint8_t h = t->lhead, i;
    if (n > lk_tx_line_space(t))
        return 0;
    for (i = 0; i < n; i++)
        t->lq[(uint8_t)(h + i) & LMASK] = (uint8_t)s[i];
    t->lhead = (uint8_t)(h + n) & LMASK; /* publish the whole line at once */
    return 1;
}

int lk_tx_pending(const lk_tx *t)
{
    return t->cur != 0 || t->fhead != t->ftail || t->lhead != t->ltail;
}

int lk_tx_next(lk_tx *t)
{
    uint8_t b;
    if (t->cur == 0) {
        if (t->fhead != t->ftail) {
            t->cur = 1;
            t->left = LK_FRAME_LEN;
        } else if (t->lhead != t->ltail) {
            t->cur = 2;
        } else {
            return -1;
        }
    }
    if (t->cur == 1) {
        b = t->fq[t->ftail];
        t->ftail = (uint8_t)(t->ftail + 1u) & FMASK;
        if (--t->left == 0)
            t->cur = 0;
        return b;
    }
    b = t->lq[t->ltail];
    t->ltail = (uint8_t)(t->ltail + 1u) & LMASK;
    if (b == '\n' || t->lhead == t->ltail)
        t->cur = 0;
    return b;
}
