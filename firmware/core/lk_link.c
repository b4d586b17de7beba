/* labkit firmware core: frames, CRC-8 and the transmit scheduler (see lk_link.h). */
#include "lk_link.h"

/* CRC-8/0x07 of every byte value (in flash on the AVR): a table lookup per byte keeps the
 * frame's CRC short inside the control ISR */
static const uint8_t crc8_table[256] LK_FLASH_TABLE = {
    0x00, 0x07, 0x0E, 0x09, 0x1C, 0x1B, 0x12, 0x15, 0x38, 0x3F, 0x36, 0x31,
    0x24, 0x23, 0x2A, 0x2D, 0x70, 0x77, 0x7E, 0x79, 0x6C, 0x6B, 0x62, 0x65,
    0x48, 0x4F, 0x46, 0x41, 0x54, 0x53, 0x5A, 0x5D, 0xE0, 0xE7, 0xEE, 0xE9,
    0xFC, 0xFB, 0xF2, 0xF5, 0xD8, 0xDF, 0xD6, 0xD1, 0xC4, 0xC3, 0xCA, 0xCD,
    0x90, 0x97, 0x9E, 0x99, 0x8C, 0x8B, 0x82, 0x85, 0xA8, 0xAF, 0xA6, 0xA1,
    0xB4, 0xB3, 0xBA, 0xBD, 0xC7, 0xC0, 0xC9, 0xCE, 0xDB, 0xDC, 0xD5, 0xD2,
    0xFF, 0xF8, 0xF1, 0xF6, 0xE3, 0xE4, 0xED, 0xEA, 0xB7, 0xB0, 0xB9, 0xBE,
    0xAB, 0xAC, 0xA5, 0xA2, 0x8F, 0x88, 0x81, 0x86, 0x93, 0x94, 0x9D, 0x9A,
    0x27, 0x20, 0x29, 0x2E, 0x3B, 0x3C, 0x35, 0x32, 0x1F, 0x18, 0x11, 0x16,
    0x03, 0x04, 0x0D, 0x0A, 0x57, 0x50, 0x59, 0x5E, 0x4B, 0x4C, 0x45, 0x42,
    0x6F, 0x68, 0x61, 0x66, 0x73, 0x74, 0x7D, 0x7A, 0x89, 0x8E, 0x87, 0x80,
    0x95, 0x92, 0x9B, 0x9C, 0xB1, 0xB6, 0xBF, 0xB8, 0xAD, 0xAA, 0xA3, 0xA4,
    0xF9, 0xFE, 0xF7, 0xF0, 0xE5, 0xE2, 0xEB, 0xEC, 0xC1, 0xC6, 0xCF, 0xC8,
    0xDD, 0xDA, 0xD3, 0xD4, 0x69, 0x6E, 0x67, 0x60, 0x75, 0x72, 0x7B, 0x7C,
    0x51, 0x56, 0x5F, 0x58, 0x4D, 0x4A, 0x43, 0x44, 0x19, 0x1E, 0x17, 0x10,
    0x05, 0x02, 0x0B, 0x0C, 0x21, 0x26, 0x2F, 0x28, 0x3D, 0x3A, 0x33, 0x34,
    0x4E, 0x49, 0x40, 0x47, 0x52, 0x55, 0x5C, 0x5B, 0x76, 0x71, 0x78, 0x7F,
    0x6A, 0x6D, 0x64, 0x63, 0x3E, 0x39, 0x30, 0x37, 0x22, 0x25, 0x2C, 0x2B,
    0x06, 0x01, 0x08, 0x0F, 0x1A, 0x1D, 0x14, 0x13, 0xAE, 0xA9, 0xA0, 0xA7,
    0xB2, 0xB5, 0xBC, 0xBB, 0x96, 0x91, 0x98, 0x9F, 0x8A, 0x8D, 0x84, 0x83,
    0xDE, 0xD9, 0xD0, 0xD7, 0xC2, 0xC5, 0xCC, 0xCB, 0xE6, 0xE1, 0xE8, 0xEF,
    0xFA, 0xFD, 0xF4, 0xF3,
};

uint8_t lk_crc8(const uint8_t *p, uint8_t n)
{
    uint8_t crc = 0x00, i;
    for (i = 0; i < n; i++)
        crc = (uint8_t)LK_RD8(&crc8_table[(crc ^ p[i]) & 0xFFu]);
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

void lk_frame_encode_mv(uint8_t out[LK_FRAME_LEN], uint16_t seq, int16_t r_mv, int16_t y_mv,
                        int16_t u_mv)
{
    uint8_t crc = 0, i;
    out[0] = LK_FRAME_SYNC;
    out[1] = (uint8_t)(seq & 0xFFu);
    out[2] = (uint8_t)((seq >> 8) & 0xFFu);
    put16(out + 3, r_mv);
    put16(out + 5, y_mv);
    put16(out + 7, u_mv);
    for (i = 1; i < 9; i++) /* lk_crc8 of bytes 1..8, inline */
        crc = (uint8_t)LK_RD8(&crc8_table[(crc ^ out[i]) & 0xFFu]);
    out[9] = crc;
}

void lk_frame_encode(uint8_t out[LK_FRAME_LEN], uint16_t seq, float r, float y, float u)
{
    lk_frame_encode_mv(out, seq, lk_millivolts(r), lk_millivolts(y), lk_millivolts(u));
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
