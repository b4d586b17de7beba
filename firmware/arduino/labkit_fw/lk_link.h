/* labkit firmware core: the serial link (firmware/PROTOCOL.md, protocol 2).
 *
 * - the 10-byte sample frame (16-bit seq) with its CRC-8 (polynomial 0x07, init 0x00, no
 *   reflection); the same CRC-8 is the "*HH" checksum of every ASCII line;
 * - CRC-16/CCITT-FALSE of a coefficient vector (the COMMIT echo);
 * - the transmit scheduler: frames (produced by the control ISR) and reply lines (produced
 *   by the main loop) sit in two single-producer/single-consumer rings; the UART "data
 *   register empty" handler takes its next byte from lk_tx_next(), which never splits a frame
 *   or a line and prefers frames, so the stream never waits behind a reply.
 * Indices are uint8_t, so on an 8-bit MCU every producer/consumer update is atomic.
 */
#ifndef LK_LINK_H
#define LK_LINK_H

#include <stdint.h>

#include "lk_config.h"

#ifdef __cplusplus
extern "C" {
#endif

#define LK_FRAME_SYNC 0xA5u
#define LK_FRAME_LEN 10u

uint8_t lk_crc8(const uint8_t *p, uint8_t n);
uint8_t lk_crc8_str(const char *s, uint8_t n); /* of n characters (the line checksum) */
uint16_t lk_crc16(const uint8_t *p, uint16_t n); /* CRC-16/CCITT-FALSE, check 0x29B1 */
/* CRC-16/CCITT-FALSE (0x1021, init 0xFFFF) over the float32 bit patterns of v[0..n),
 * each sent least significant byte first */
uint16_t lk_crc16_floats(const float *v, uint16_t n);
/* "TEXT*HH": 1 and the length of TEXT when the line ends in the right checksum, else 0 */
int lk_line_check(const char *line, uint8_t len, uint8_t *textlen);
int16_t lk_millivolts(float v); /* rounded, saturating to int16 */
void lk_frame_encode(uint8_t out[LK_FRAME_LEN], uint16_t seq, float r, float y, float u);
/* the same frame from values already in millivolts (integer only: the AVR's stream path) */
void lk_frame_encode_mv(uint8_t out[LK_FRAME_LEN], uint16_t seq, int16_t r_mv, int16_t y_mv,
                        int16_t u_mv);
/* Millivolts of a converter code by one integer multiply, rounded half up (exact, no float):
 * ADC code of a (1 << bits)-code converter referred to vref_mv: code * vref_mv / 2^bits;
 * PWM duty of a top-count timer spanning vmax_mv: duty * vmax_mv / top, by the multiplier
 * LK_DUTY_MV_MUL (vmax_mv * 2^17 / top, rounded), exact for top <= 255 and vmax_mv < 32768:
 * its error, at most top * 0.5 / 2^17 mV, is below the distance 0.5 / top mV of the nearest
 * half-way value (tests/test_core.c checks every duty of both Uno boards against the float
 * conversion). */
#define LK_CODE_MV(code, vref_mv, bits) \
    ((int16_t)(((uint32_t)(code) * (uint32_t)(vref_mv) + (1ul << ((bits) - 1))) >> (bits)))
#define LK_DUTY_MV_MUL(vmax_mv, top) \
    ((uint32_t)(((uint64_t)(vmax_mv) * 131072u * 2u + (top)) / (2u * (top))))
#define LK_DUTY_MV(duty, mul) ((int16_t)(((uint32_t)(duty) * (mul) + 65536ul) >> 17))

typedef struct {
    uint8_t fq[LK_TXQ_FRAME];
    uint8_t lq[LK_TXQ_LINE];
    volatile uint8_t fhead, ftail; /* frame ring: producer = control ISR */
    volatile uint8_t lhead, ltail; /* line ring: producer = main loop */
    uint8_t cur;                   /* consumer state: 0 idle, 1 in a frame, 2 in a line */
    uint8_t left;                  /* bytes left of the current frame */
    volatile uint16_t dropped;     /* frames dropped because the frame ring was full */
} lk_tx;

void lk_tx_init(lk_tx *t);
/* Queue one frame (from the control ISR). Returns 0 and counts a drop when full. */
int lk_tx_put_frame(lk_tx *t, const uint8_t f[LK_FRAME_LEN]);
/* Free space in the line ring; queue a whole line (with its '\n') only when it fits. */
uint8_t lk_tx_line_space(const lk_tx *t);
int lk_tx_put_line(lk_tx *t, const char *s, uint8_t n);
/* Next byte to send, or -1 when there is nothing (the UART handler then disables itself). */
int lk_tx_next(lk_tx *t);
int lk_tx_pending(const lk_tx *t);

#ifdef __cplusplus
}
#endif

#endif
