/* labkit firmware core: fixed-point controllers, see lk_q15.h (the vector and the arithmetic)
 * and labkit/fixedpoint.py (the bit-exact Python reference and the scaling).
 *
 * PID: seed 001 eq. 3.19; SOS: the sections of seed 000 eq. 23-25 in direct form I (its states
 * are the sections' inputs and outputs, bounded signals: no internal overflow); RST: seed 002;
 * SS: seed 001 ch. 5 with the errata's integrator.  Seed 002 (Q0.15) for the number format.
 */
#include "lk_q15.h"

#include <string.h>

#include "lk_ctrl.h"

#if defined(__GNUC__)
#define LK_INLINE static inline __attribute__((always_inline))
#define LK_STEP static __attribute__((noinline)) /* own prologue: saves only its registers */
#else
#define LK_INLINE static inline
#define LK_STEP static
#endif

LK_INLINE int16_t sat16(int32_t x)
{
    if (x > INT16_MAX)
        return INT16_MAX;
    if (x < INT16_MIN)
        return INT16_MIN;
    return (int16_t)x;
}

/* rshr(acc, 16) and rshr(acc, 15) (the Q31 integrators, the Q15 coefficients) from the upper
 * word hi and the lower word lo of acc = hi 2^16 + lo: a register move and a compare instead
 * of fifteen shifts, exact for every int32 (no bias is added: nothing can overflow) */
LK_INLINE int32_t rshr16(int32_t acc)
{
    int32_t hi = (int16_t)(uint16_t)((uint32_t)acc >> 16);
    return hi + (((uint16_t)acc & 0x8000u) ? 1 : 0);
}

LK_INLINE int32_t rshr15(int32_t acc)
{
    int32_t hi = (int16_t)(uint16_t)((uint32_t)acc >> 16);
    uint16_t lo = (uint16_t)acc;
    return 2 * hi + (lo >= 49152u ? 2 : lo >= 16384u ? 1 : 0);
}

/* floor((acc + 2^(f-1)) / 2^f), round half up, computed as ((acc >> (f-1)) + 1) >> 1: the
 * same integer, and for f >= 2 no sum that could overflow.  The AVR shifts a 32-bit value one
 * bit per 4 instructions: whole bytes go first (a shift by 16 or 8 is a register move). */
LK_INLINE int32_t rshr(int32_t acc, uint8_t f)
{
    uint8_t s;
    if (f == 15)
        return rshr15(acc);
    if (f == 16)
        return rshr16(acc);
    if (f == 0)
        return acc;
    if (f == 1)
        return (acc >> 1) + (acc & 1); /* (acc >> 0) + 1 could overflow */
    s = (uint8_t)(f - 1);
    if (s >= 16) {
        int16_t h = (int16_t)(acc >> 16);
        h = (int16_t)(h >> (s - 16));
        return ((int32_t)h + 1) >> 1;
    }
    if (s >= 8) {
        acc >>= 8;
        s = (uint8_t)(s - 8);
    }
    return ((acc >> s) + 1) >> 1;
}

LK_INLINE int32_t add32(int32_t a, int32_t b)
{
    uint32_t s = (uint32_t)a + (uint32_t)b;
    /* overflow when a and b have the same sign and the sum the other one */
    if (!((a ^ b) & INT32_MIN) && (((uint32_t)a ^ s) & 0x80000000ul))
        return a < 0 ? INT32_MIN : INT32_MAX;
    return (int32_t)s;
}

LK_INLINE int32_t q31(int32_t p, uint8_t f)
{
    uint8_t k;
    if (f >= 16)
        return rshr(p, (uint8_t)(f - 16));
    k = (uint8_t)(16 - f);
    if (p > (INT32_MAX >> k))
        return INT32_MAX;
    if (p < (INT32_MIN >> k))
        return INT32_MIN;
    return p * ((int32_t)1 << k);
}

/* acc + a * b, the 16 x 16 -> 32 multiply-accumulate.  On the AVR: four hardware 8 x 8
 * products (MULS, MUL, MULSU, MULSU: Atmel AVR201's signed 16 x 16) added straight into the
 * accumulator, 24 cycles, instead of a call to libgcc's __mulhisi3 and a 32-bit add.  The
 * sums never overflow (L1 rule), the C fallback is plain arithmetic. */
LK_INLINE int32_t mac(int32_t acc, int16_t a, int16_t b)
{
#if defined(__AVR__) && defined(__AVR_HAVE_MUL__)
    uint8_t z;
    __asm__("clr %[z]\n\t"
            "muls %B[x], %B[y]\n\t"
            "add %C[acc], r0\n\t"
            "adc %D[acc], r1\n\t"
            "mul %A[x], %A[y]\n\t"
            "add %A[acc], r0\n\t"
            "adc %B[acc], r1\n\t"
            "adc %C[acc], %[z]\n\t"
            "adc %D[acc], %[z]\n\t"
            "mulsu %B[x], %A[y]\n\t"
            "sbc %D[acc], %[z]\n\t"
            "add %B[acc], r0\n\t"
            "adc %C[acc], r1\n\t"
            "adc %D[acc], %[z]\n\t"
            "mulsu %B[y], %A[x]\n\t"
            "sbc %D[acc], %[z]\n\t"
            "add %B[acc], r0\n\t"
            "adc %C[acc], r1\n\t"
            "adc %D[acc], %[z]\n\t"
            "clr __zero_reg__"
            : [acc] "+r"(acc), [z] "=&r"(z)
            : [x] "a"(a), [y] "a"(b)
            : "r0");
    return acc;
#else
    return acc + (int32_t)a * b;
#endif
}

int16_t lk_q15_sat16(int32_t x) { return sat16(x); }
int32_t lk_q15_mac(int32_t acc, int16_t a, int16_t b) { return mac(acc, a, b); }
int32_t lk_q15_rshr(int32_t acc, uint8_t f) { return rshr(acc, f); }
int32_t lk_q15_add32(int32_t a, int32_t b) { return add32(a, b); }
int32_t lk_q15_q31(int32_t p, uint8_t f) { return q31(p, f); }

int16_t lk_q15_from_code(uint16_t code, uint8_t bits)
{
    return (int16_t)(code << (15 - bits));
}

uint16_t lk_q15_to_duty(int16_t u, uint16_t top)
{
    if (u <= 0)
        return 0;
    /* u > 0 and top <= 2^15 - 1 (checked by the caller's constant): a signed product */
    return (uint16_t)(mac(16384, u, (int16_t)top) >> 15);
}

int16_t lk_q15_to_mv(int16_t u, uint16_t fs_mv)
{
    /* rshr(u fs, 15): |u fs| < 2^30, so the rounded sum shifted left once has the result in
     * its upper 16 bits (one shift instead of fourteen) */
    int32_t a = mac(16384, u, (int16_t)fs_mv);
    return (int16_t)(uint16_t)(((uint32_t)a << 1) >> 16);
}

static int16_t clamp16(int32_t v, int16_t lo, int16_t hi)
{
    return v < lo ? lo : v > hi ? hi : (int16_t)v;
}

/* sum c[j] * x[j], j < n: exact in int32 (the export's L1 rule) */
static int32_t dot(const int16_t *c, const int16_t *x, uint8_t n)
{
    int32_t acc = 0;
    uint8_t j;
    for (j = 0; j < n; j++)
        acc = mac(acc, c[j], x[j]);
    return acc;
}

uint16_t lk_q15_vector_len(uint8_t type, const int16_t *v, uint16_t avail)
{
    switch (type) {
    case LK_PID:
        return 12;
    case LK_SOS:
        if (avail < 1 || v[0] < 1 || v[0] > LK_MAX_SOS)
            return 0;
        return (uint16_t)(1 + 7 * v[0] + 2);
    case LK_RST:
        if (avail < 3 || v[0] < 0 || v[0] > LK_MAX_RST || v[1] < 0 || v[1] > LK_MAX_RST ||
            v[2] < 0 || v[2] > LK_MAX_RST)
            return 0;
        return (uint16_t)(6 + v[0] + 1 + v[1] + v[2] + 1 + 2);
    case LK_SS:
        if (avail < 1 || v[0] < 1 || v[0] > LK_MAX_SS)
            return 0;
        return (uint16_t)(1 + v[0] * (v[0] + 3) + v[0] + 5);
    default:
        return 0;
    }
}

static int shift_ok(int16_t f) { return f >= 0 && f <= 30; }
/* the shift of a sum: >= 2 keeps the sum of three rounded sums (RST) inside int32 */
static int sum_shift_ok(int16_t f) { return f >= 2 && f <= 30; }

/* the L1 rule: sum |c_q| < 2^16, so that a sum of products with |x| <= 2^15 stays in int32 */
static int l1_ok(const int16_t *c, uint8_t n)
{
    uint32_t s = 0;
    uint8_t j;
    for (j = 0; j < n; j++)
        s += (uint32_t)(c[j] < 0 ? -(int32_t)c[j] : c[j]);
    return s < 65536ul;
}

int lk_q15_init(lk_q15 *c, uint8_t type, const int16_t *v, uint16_t len)
{
    uint16_t need, k, i, j;
    if (type != LK_PID && type != LK_SOS && type != LK_RST && type != LK_SS)
        return LK_COEF_TYPE;
    need = lk_q15_vector_len(type, v, len);
    if (need == 0 || need != len)
        return LK_COEF_SIZE;
    if (!(v[len - 2] < v[len - 1]) && type != LK_PID)
        return LK_COEF_CLAMP;
    memset(c, 0, sizeof *c);
    c->type = type;
    if (type == LK_PID) {
        lk_q15_pid *p = &c->c.pid;
        if (!shift_ok(v[1]) || !shift_ok(v[3]) || !shift_ok(v[6]) || !shift_ok(v[8]))
            return LK_COEF_SIZE;
        if (!(v[9] < v[10]))
            return LK_COEF_CLAMP;
        if (v[11] < 0 || v[11] > 2)
            return LK_COEF_TYPE;
        p->kp = v[0]; p->fp = (uint8_t)v[1]; p->ki = v[2]; p->fi = (uint8_t)v[3];
        p->ad = v[4]; p->bd = v[5]; p->fd = (uint8_t)v[6]; p->kb = v[7]; p->fb = (uint8_t)v[8];
        p->umin = v[9]; p->umax = v[10]; p->aw = (uint8_t)v[11];
        if (p->ad == INT16_MIN)
            return LK_COEF_UNSTABLE; /* ad = -1 */
    } else if (type == LK_SOS) {
        lk_q15_sos *s = &c->c.sos;
        s->n = (uint8_t)v[0];
        for (i = 0, k = 1; i < s->n; i++, k += 7) {
            lk_q15_sec *q = &s->s[i];
            if (!sum_shift_ok(v[k + 3]) || !sum_shift_ok(v[k + 6]))
                return LK_COEF_SIZE;
            q->b0 = v[k]; q->b1 = v[k + 1]; q->b2 = v[k + 2]; q->fb = (uint8_t)v[k + 3];
            q->a1 = v[k + 4]; q->a2 = v[k + 5]; q->fa = (uint8_t)v[k + 6];
            if (q->a1 == INT16_MIN || q->a2 == INT16_MIN)
                return LK_COEF_SIZE; /* -a must fit: the export keeps |c_q| <= 2^15 - 1 */
            q->na1 = (int16_t)-q->a1; /* the step only adds products */
            q->na2 = (int16_t)-q->a2;
            if (!l1_ok(v + k, 3) || !l1_ok(v + k + 4, 2))
                return LK_COEF_SIZE;
        }
        s->umin = v[k]; s->umax = v[k + 1];
    } else if (type == LK_RST) {
        lk_q15_rst *r = &c->c.rst;
        r->nr = (uint8_t)v[0]; r->ns = (uint8_t)v[1]; r->nt = (uint8_t)v[2];
        if (!sum_shift_ok(v[3]) || !sum_shift_ok(v[4]) || !sum_shift_ok(v[5]))
            return LK_COEF_SIZE;
        r->fr = (uint8_t)v[3]; r->fs = (uint8_t)v[4]; r->ft = (uint8_t)v[5];
        k = 6;
        for (i = 0; i <= r->nr; i++) r->r[i] = v[k++];
        for (i = 1; i <= r->ns; i++) r->s[i] = v[k++];
        for (i = 0; i <= r->nt; i++) r->t[i] = v[k++];
        r->umin = v[k]; r->umax = v[k + 1];
        if (!l1_ok(r->r, (uint8_t)(r->nr + 1)) || !l1_ok(r->s + 1, r->ns) ||
            !l1_ok(r->t, (uint8_t)(r->nt + 1)))
            return LK_COEF_SIZE;
    } else {
        lk_q15_ss *s = &c->c.ss;
        uint8_t n = (uint8_t)v[0];
        s->n = n;
        k = 1;
        for (i = 0; i < n; i++) {
            for (j = 0; j < (uint16_t)(n + 2); j++)
                s->row[i].a[j] = v[k++];
            if (!sum_shift_ok(v[k]))
                return LK_COEF_SIZE;
            s->row[i].f = (uint8_t)v[k++];
            if (!l1_ok(s->row[i].a, (uint8_t)(n + 2)))
                return LK_COEF_SIZE;
        }
        for (i = 0; i < n; i++) s->k[i] = v[k++];
        if (!sum_shift_ok(v[k])) return LK_COEF_SIZE;
        s->fk = (uint8_t)v[k++];
        s->ki = v[k++];
        if (!shift_ok(v[k])) return LK_COEF_SIZE;
        s->fki = (uint8_t)v[k++];
        s->umin = v[k]; s->umax = v[k + 1];
        if (!l1_ok(s->k, n))
            return LK_COEF_SIZE;
    }
    lk_q15_reset(c);
    return LK_COEF_OK;
}

void lk_q15_reset(lk_q15 *c)
{
    uint8_t i;
    switch (c->type) {
    case LK_PID:
        c->c.pid.I = 0;
        c->c.pid.D = c->c.pid.e1 = c->c.pid.y1 = 0;
        c->c.pid.first = 1;
        break;
    case LK_SOS:
        for (i = 0; i < LK_MAX_SOS; i++)
            c->c.sos.s[i].x1 = c->c.sos.s[i].x2 = c->c.sos.s[i].w1 = c->c.sos.s[i].w2 = 0;
        break;
    case LK_RST:
        memset(c->c.rst.rh, 0, sizeof c->c.rst.rh);
        memset(c->c.rst.yh, 0, sizeof c->c.rst.yh);
        memset(c->c.rst.uh, 0, sizeof c->c.rst.uh);
        break;
    case LK_SS:
        memset(c->c.ss.x, 0, sizeof c->c.ss.x);
        c->c.ss.Z = 0;
        break;
    default:
        break;
    }
}

LK_STEP int16_t step_pid(lk_q15_pid *p, int16_t r, int16_t y)
{
    int16_t e, dy, u;
    int32_t In, v, ke;
    if (p->first) {
        p->y1 = y; /* bumpless start */
        p->first = 0;
    }
    e = sat16((int32_t)r - y);
    dy = sat16((int32_t)y - p->y1);
    p->D = sat16(rshr(mac(0, p->ad, p->D), 15) - rshr(mac(0, p->bd, dy), p->fd));
    ke = mac(0, p->ki, e);
    /* ki (e + e1) as two products: |ki| <= 2^15 - 1 keeps their sum inside int32 */
    In = add32(p->I, q31(mac(ke, p->ki, p->e1), p->fi));
    v = rshr(mac(0, p->kp, e), p->fp) + rshr(In, 16) + p->D;
    u = clamp16(v, p->umin, p->umax);
    if (p->aw == 1 && u != v && ((v > u) == (ke > 0)) && ke != 0)
        In = p->I; /* conditional integration: (v - u) (ki e) > 0 */
    else if (p->aw == 2)
        In = add32(In, q31(mac(0, p->kb, sat16((int32_t)u - v)), p->fb));
    p->I = In;
    p->e1 = e;
    p->y1 = y;
    return u;
}

LK_STEP int16_t step_sos(lk_q15_sos *s, int16_t r, int16_t y)
{
    int16_t x = sat16((int32_t)r - y);
    lk_q15_sec *q = s->s, *end = s->s + s->n;
    for (; q < end; q++) {
        int32_t nb = mac(mac(mac(0, q->b0, x), q->b1, q->x1), q->b2, q->x2);
        int32_t na = mac(mac(0, q->na1, q->w1), q->na2, q->w2);
        int16_t w = sat16(rshr(nb, q->fb) + rshr(na, q->fa));
        q->x2 = q->x1;
        q->x1 = x;
        q->w2 = q->w1;
        q->w1 = w;
        x = w;
    }
    return clamp16(x, s->umin, s->umax);
}

static void shift_in(int16_t *h, uint8_t n, int16_t x)
{
    /* h[n] = h[n-1], ..., h[1] = h[0]; h[0] = x */
    int16_t *p = h + n;
    for (; p > h; p--)
        p[0] = p[-1];
    h[0] = x;
}

LK_STEP int16_t step_rst(lk_q15_rst *c, int16_t r, int16_t y)
{
    int32_t v;
    int16_t u;
    shift_in(c->rh, c->nt, r);
    shift_in(c->yh, c->nr, y);
    shift_in(c->uh, c->ns, 0); /* uh[1..ns] = u(k-1)..u(k-ns); uh[0] set below */
    v = rshr(dot(c->t, c->rh, (uint8_t)(c->nt + 1)), c->ft) -
        rshr(dot(c->r, c->yh, (uint8_t)(c->nr + 1)), c->fr) -
        rshr(dot(c->s + 1, c->uh + 1, c->ns), c->fs);
    u = clamp16(v, c->umin, c->umax);
    c->uh[0] = u; /* the clamped u enters the history (anti-windup) */
    return u;
}

LK_STEP int16_t step_ss(lk_q15_ss *s, int16_t r, int16_t y)
{
    int16_t xn[LK_MAX_SS], u, e;
    int32_t v, ke;
    uint8_t i, n = s->n;
    v = rshr(s->Z, 16) - rshr(dot(s->k, s->x, n), s->fk);
    u = clamp16(v, s->umin, s->umax);
    e = sat16((int32_t)r - y);
    ke = mac(0, s->ki, e);
    if (!(u != v && ((v > u) == (ke > 0)) && ke != 0))
        s->Z = add32(s->Z, q31(ke, s->fki)); /* conditional integration */
    s->x[n] = u;
    s->x[n + 1] = y;
    for (i = 0; i < n; i++)
        xn[i] = sat16(rshr(dot(s->row[i].a, s->x, (uint8_t)(n + 2)), s->row[i].f));
    for (i = 0; i < n; i++)
        s->x[i] = xn[i];
    return u;
}

int16_t lk_q15_step(lk_q15 *c, int16_t r, int16_t y)
{
    switch (c->type) {
    case LK_PID:
        return step_pid(&c->c.pid, r, y);
    case LK_SOS:
        return step_sos(&c->c.sos, r, y);
    case LK_RST:
        return step_rst(&c->c.rst, r, y);
    case LK_SS:
        return step_ss(&c->c.ss, r, y);
    default:
        return 0;
    }
}
