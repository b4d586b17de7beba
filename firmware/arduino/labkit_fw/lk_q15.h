/* labkit firmware core: fixed-point controllers (PID, SOS, RST, SS observer) for the AVR.
 *
 * Seed 002's argument in code: 16-bit coefficients and signals, products 16 x 16 -> 32 bits on
 * the ATmega328P's hardware multiplier, exact 32-bit sums, one rounding shift per sum and
 * saturation instead of wrap-around.  The float32 path (lk_ctrl.h) stays the reference on the
 * F28335; labkit/fixedpoint.py is the bit-exact Python reference of this file and chooses the
 * scaling (what the export writes, firmware/core/lk_q15.h documents the vector).
 *
 * Signals: r and y are Q15 fractions of the board's input full scale Y (r_q = r / Y * 32768),
 * u a Q15 fraction of the actuator full scale U.  Each coefficient group g is stored as int16
 * c_q with its number of fractional bits f (c = c_q / 2^f, 0 <= f <= 30): a sum
 * acc = sum c_q[j] * x_q[j] is exact in int32 because the export keeps sum |c_q| < 2^16
 * (L1 rule), and its result is rshr(acc, f) = floor((acc + 2^(f-1)) / 2^f).  Integrators
 * (PID I, SS ki*z) are int32 Q31 fractions of U.
 *
 * Parameter vectors (int16 words, the `LK_Q15_PARAMS` of a --fixed-point header):
 *   PID  kp fp ki fi ad bd fd kb fb umin umax aw                          (12 words; ad: f = 15)
 *        e = sat(r - y); P = rshr(kp e, fp); D = sat(rshr(ad D, 15) - rshr(bd sat(y - y1), fd));
 *        I' = sat(I + q31(ki e + ki e1, fi)); v = P + rshr(I', 16) + D; u = clamp(v);
 *        aw 1: I' = I when u != v and (v - u)(ki e) > 0; aw 2: I' = sat(I' + q31(kb sat(u - v), fb))
 *   SOS  n, n x [b0 b1 b2 fb a1 a2 fa], umin umax        (1 + 7n + 2 words; direct form I, x = e)
 *        w = sat(rshr(b0 x + b1 x1 + b2 x2, fb) + rshr(-a1 w1 - a2 w2, fa)); x = w; u = clamp(x)
 *        (numerator and denominator each with its own exponent: a small gain folded into
 *        the b's keeps its precision next to a1 ~ -2)
 *   RST  nr ns nt fr fs ft, r0..r_nr, s1..s_ns, t0..t_nt, umin umax
 *        v = rshr(T.[r, r1..], ft) - rshr(R.[y, y1..], fr) - rshr(S.[u1..], fs); u = clamp(v)
 *   SS   n, n x [F_i0..F_i(n-1) Bd_i L_i f_i], K_0..K_(n-1) fk, ki fki, umin umax
 *        (1 + n(n+3) + n + 5 words; F = Ad - L Cd, the observer in the form whose L1 norms
 *        bound the states: x' = F x + Bd u + L y)
 *        v = rshr(Z, 16) - rshr(K.x, fk); u = clamp(v); unless (u != v and (v-u)(ki e) > 0):
 *        Z = sat(Z + q31(ki sat(r - y), fki)); x_i = sat(rshr(F_i.x + Bd_i u + L_i y, f_i))
 * Every shift of a sum (SOS fb fa, RST fr fs ft, SS f_i fk) is 2..30.
 * q31(p, f) brings a product with f + 15 fractional bits to Q31 (rounded right shift by
 * f - 16, or saturating left shift by 16 - f).  sat() saturates to int16 (int32 for I, Z).
 *
 * Portable C99 (arithmetic right shift of negative values, as gcc, avr-gcc and cl2000 do).
 */
#ifndef LK_Q15_H
#define LK_Q15_H

#include <stdint.h>

#include "lk_config.h"

#ifdef __cplusplus
extern "C" {
#endif

#define LK_Q15_MAX_WORDS (1 + LK_MAX_SS * (LK_MAX_SS + 3) + LK_MAX_SS + 5)

typedef struct {
    int16_t kp, ki, ad, bd, kb, umin, umax;
    uint8_t fp, fi, fd, fb, aw, first;
    int32_t I;
    int16_t D, e1, y1;
} lk_q15_pid;

typedef struct {
    int16_t b0, b1, b2, a1, a2, na1, na2; /* na = -a, set at init */
    uint8_t fb, fa;
    int16_t x1, x2, w1, w2;
} lk_q15_sec;

typedef struct {
    uint8_t n;
    int16_t umin, umax;
    lk_q15_sec s[LK_MAX_SOS];
} lk_q15_sos;

typedef struct {
    uint8_t nr, ns, nt, fr, fs, ft;
    int16_t umin, umax;
    int16_t r[LK_MAX_RST + 1], s[LK_MAX_RST + 1], t[LK_MAX_RST + 1]; /* s[0] unused */
    /* histories, newest first: h[0] = x(k), h[1] = x(k-1) ... (index 0 written each step) */
    int16_t rh[LK_MAX_RST + 1], yh[LK_MAX_RST + 1], uh[LK_MAX_RST + 1];
} lk_q15_rst;

typedef struct {
    int16_t a[LK_MAX_SS + 2]; /* F_i0..F_i(n-1), Bd_i, L_i */
    uint8_t f;
} lk_q15_row;

typedef struct {
    uint8_t n, fk, fki;
    int16_t k[LK_MAX_SS], ki, umin, umax;
    lk_q15_row row[LK_MAX_SS];
    int16_t x[LK_MAX_SS + 2]; /* x_0..x_(n-1), then u and y (the rows' inputs) */
    int32_t Z;
} lk_q15_ss;

typedef struct {
    uint8_t type; /* enum lk_type of lk_ctrl.h */
    union {
        lk_q15_pid pid;
        lk_q15_sos sos;
        lk_q15_rst rst;
        lk_q15_ss ss;
    } c;
} lk_q15;

/* Words a vector of this type must have given its first words (0: bad order fields). */
uint16_t lk_q15_vector_len(uint8_t type, const int16_t *v, uint16_t avail);

/* Validate (sizes, shifts 0..30, umin < umax, aw in 0..2) and load; state reset.
 * Returns 0 when accepted, else the enum lk_coef_err of lk_ctrl.h (LK_COEF_SIZE...). */
int lk_q15_init(lk_q15 *c, uint8_t type, const int16_t *v, uint16_t len);

void lk_q15_reset(lk_q15 *c);

/* One step: r, y in Q15 of the input full scale; returns u in Q15 of the actuator full scale,
 * clamped to umin..umax.  Integer arithmetic cannot produce NaN: saturation is the guard. */
int16_t lk_q15_step(lk_q15 *c, int16_t r, int16_t y);

/* Converters for the dispatcher (integer all the way from the ADC to the PWM):
 * lk_q15_from_code: an n-bit converter code (0 .. 2^n - 1) as Q15 of the converter's full
 *   scale (the export's Y when it is the ADC reference): code << (15 - n);
 * lk_q15_to_duty: u (Q15 of the actuator full scale U) as a PWM compare value 0..top for a
 *   PWM whose full duty is U: round(u top / 2^15), 0 below 0;
 * lk_q15_to_mv: u in millivolts for the stream frame, fs_mv = the full scale in mV. */
int16_t lk_q15_from_code(uint16_t code, uint8_t bits);
uint16_t lk_q15_to_duty(int16_t u, uint16_t top);
int16_t lk_q15_to_mv(int16_t u, uint16_t fs_mv);

/* The primitives (exposed for the host tests). */
int16_t lk_q15_sat16(int32_t x);
int32_t lk_q15_rshr(int32_t acc, uint8_t f);
int32_t lk_q15_q31(int32_t p, uint8_t f);
int32_t lk_q15_add32(int32_t a, int32_t b);
int32_t lk_q15_mac(int32_t acc, int16_t a, int16_t b); /* acc + a b (inline asm on the AVR) */

#ifdef __cplusplus
}
#endif

#endif
