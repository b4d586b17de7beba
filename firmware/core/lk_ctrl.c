/* labkit firmware core: float32 controllers, see lk_ctrl.h and firmware/PROTOCOL.md §3.
 *
 * PID: seed 001 eq. 3.19 (Tustin, derivative on the measurement with filter N; the e(t_k)
 * and y coefficients as corrected in the errata for eq. 3.21).  SOS: transposed direct form II
 * (the recursive equations of seed 000 eq. 23-25 factored into sections).  RST: seed 002,
 * S(q^-1) u = T(q^-1) r - R(q^-1) y.  SS: seed 001 ch. 5 (state feedback, integral action with
 * xdot_I = r - c x as corrected for eq. 5.34, full-order observer).
 */
#include "lk_ctrl.h"

#include <string.h>

#if defined(__GNUC__)
#define LK_HOT_INLINE static inline __attribute__((always_inline))
#else
#define LK_HOT_INLINE static inline
#endif
#if defined(__AVR__) && defined(__GNUC__)
/* the step is soft-float calls and their operands: -O2 schedules them better than the -Os of
 * the rest of the firmware (simavr: the n = 4 observer 1.7 % faster); COMMIT stays -Os */
#define LK_FAST __attribute__((optimize("O2")))
#else
#define LK_FAST
#endif

/* the bits of a float32 (a union: C99 TC3 6.5.2.3; no memcpy call on the AVR) */
typedef union {
    float f;
    int32_t i;
    uint32_t u;
} f32bits;

static int finite_f(float x)
{
    /* IEEE 754 binary32: finite unless the exponent field is all ones (Inf, NaN). A bit test,
     * not float arithmetic: two integer instructions instead of a soft-float subtraction. */
    f32bits b;
    b.f = x;
    return (b.u & 0x7F800000ul) != 0x7F800000ul;
}

static float absf(float x) { return x < 0.0f ? -x : x; }

/* The bits of a float as an int32 that orders like the float (any non-NaN value; -0 sorts
 * just below +0): compares in a few integer instructions instead of a soft-float call. */
static int32_t ordf(float x)
{
    f32bits b;
    b.f = x;
    return b.i < 0 ? (int32_t)(b.i ^ 0x7FFFFFFFl) : b.i;
}

/* 1 when a and b are not the same float32 (bit pattern) */
static int diff_f(float a, float b)
{
    f32bits x, y;
    x.f = a;
    y.f = b;
    return x.u != y.u;
}

/* v < lo ? lo : v > hi ? hi : v.  As the float comparison, except that v = -0 with lo = +0
 * gives +0 (a zero's sign, which never reaches a nonzero result) and a NaN v comes out as
 * any of the three: the guard tests v itself, before the clamp. */
static float clampf(float v, float lo, float hi)
{
    int32_t o = ordf(v);
    if (o < ordf(lo))
        return lo;
    if (o > ordf(hi))
        return hi;
    return v;
}

/* An order field: integer-valued, 0 <= n <= max. Returns -1 when invalid. */
static int order_field(float x, int lo, int max)
{
    int n;
    if (!finite_f(x) || x < (float)lo || x > (float)max)
        return -1;
    n = (int)x;
    if ((float)n != x)
        return -1;
    return n;
}

/* Schur-Cohn / Jury step-down on p[0..n], in place (p is overwritten). */
static int schur_inplace(float *p, uint8_t n)
{
    uint8_t m, i;
    for (i = 0; i <= n; i++)
        if (!finite_f(p[i]))
            return 0;
    if (p[0] == 0.0f)
        return 0;
    for (m = n; m > 0; m--) {
        /* Schur-Cohn step: B(z) = (A(z) - k A*(z)) / z, k = a_m / a_0; stable iff |k| < 1 and
         * B stable (Jury's table, one row per step). In place, pairs (i, m - i) together. */
        float k = p[m] / p[0];
        if (!(absf(k) < 1.0f))
            return 0;
        for (i = 0; 2 * i <= m; i++) {
            float lo = p[i], hi = p[m - i];
            p[i] = lo - k * hi;
            if (m - i < m && m - i != i)
                p[m - i] = hi - k * lo;
        }
        if (!(p[0] > 0.0f || p[0] < 0.0f))
            return 0;
    }
    return 1;
}

int lk_schur_stable(const float *a, uint8_t n)
{
    float p[LK_MAX_RST + 2];
    uint8_t i;
    if (n > LK_MAX_RST + 1)
        return 0;
    for (i = 0; i <= n; i++)
        p[i] = a[i];
    return schur_inplace(p, n);
}

int lk_poly_stable_int(const float *a, uint8_t n)
{
    float at1 = 0.0f, mag = 0.0f, p[LK_MAX_RST + 2]; /* one buffer: COMMIT's stack is small */
    uint8_t i;
    if (n == 0)
        return finite_f(a[0]) && a[0] != 0.0f;
    for (i = 0; i <= n; i++) {
        if (!finite_f(a[i]))
            return 0;
        at1 += a[i];
        mag += absf(a[i]);
    }
    if (absf(at1) <= 1e-5f * mag) {
        /* a root at z = 1 (within float32 rounding): deflate by (z - 1), then the remaining
         * roots must be strictly inside the unit circle (a second root at 1 is refused). */
        if (n > LK_MAX_RST + 2)
            return 0;
        p[0] = a[0];
        for (i = 1; i < n; i++)
            p[i] = a[i] + p[i - 1];
        return schur_inplace(p, (uint8_t)(n - 1));
    }
    if (n > LK_MAX_RST + 1)
        return 0;
    for (i = 0; i <= n; i++)
        p[i] = a[i];
    return schur_inplace(p, n);
}

/* element (i, l) of the matrix whose characteristic polynomial is wanted: M itself or, when M
 * is null, the observer matrix Ad - L Cd of s computed on the fly: the same float expression
 * a copy of the matrix would hold, without 64 bytes more of stack at COMMIT */
static float cp_elem(const float *M, const lk_ss *s, uint8_t n, uint8_t i, uint8_t l)
{
    return M ? M[i * n + l] : s->Ad[i * n + l] - s->L[i] * s->Cd[l];
}

/* Mk: n x n scratch (COMMIT passes room inside the staging slot, see lk_ctrl.h) */
static void charpoly(const float *M, const lk_ss *s_, uint8_t n, float *c, float *Mk)
{
    /* Faddeev-LeVerrier: M_0 = 0, c_0 = 1, M_k = A M_{k-1} + c_{k-1} I,
     * c_k = -tr(A M_k) / k; det(zI - A) = z^n + c_1 z^(n-1) + ... + c_n.
     * M_k is updated one column at a time (column j of A M only needs column j of M). */
    float col[LK_MAX_SS];
    uint8_t k, i, j, l;
    memset(Mk, 0, (size_t)n * n * sizeof Mk[0]);
    c[0] = 1.0f;
    for (k = 1; k <= n; k++) {
        float tr = 0.0f;
        for (j = 0; j < n; j++) {
            for (i = 0; i < n; i++) {
                float s = 0.0f;
                for (l = 0; l < n; l++)
                    s += cp_elem(M, s_, n, i, l) * Mk[l * n + j];
                col[i] = s + (i == j ? c[k - 1] : 0.0f);
            }
            for (i = 0; i < n; i++)
                Mk[i * n + j] = col[i];
        }
        for (i = 0; i < n; i++)
            for (l = 0; l < n; l++)
                tr += cp_elem(M, s_, n, i, l) * Mk[l * n + i];
        c[k] = -tr / (float)k;
    }
}

void lk_charpoly(const float *M, uint8_t n, float *c)
{
    float Mk[LK_MAX_SS * LK_MAX_SS];
    charpoly(M, 0, n, c, Mk);
}

/* the scratch member of the union must not make lk_ctrl larger (lk_rst sets its size) */
typedef char lk_scratch_fits[sizeof(((lk_ctrl *)0)->c.scratch) <= sizeof(lk_rst) ? 1 : -1];

uint16_t lk_ctrl_vector_len(uint8_t type, const float *v, uint16_t avail)
{
    int n, nr, ns, nt;
    switch (type) {
    case LK_PID:
        return 8;
    case LK_SOS:
        if (avail < 1 || (n = order_field(v[0], 1, LK_MAX_SOS)) < 0)
            return 0;
        return (uint16_t)(5 * n + 4);
    case LK_RST:
        if (avail < 3 || (nr = order_field(v[0], 0, LK_MAX_RST)) < 0 ||
            (ns = order_field(v[1], 0, LK_MAX_RST)) < 0 ||
            (nt = order_field(v[2], 0, LK_MAX_RST)) < 0)
            return 0;
        return (uint16_t)(nr + ns + nt + 7);
    case LK_SS:
        if (avail < 1 || (n = order_field(v[0], 1, LK_MAX_SS)) < 0)
            return 0;
        return (uint16_t)((n + 2) * (n + 2));
    default:
        return 0;
    }
}

enum lk_coef_err lk_ctrl_init(lk_ctrl *c, uint8_t type, const float *v, uint16_t len)
{
    uint16_t need, i;
    lk_ctrl *tp = c; /* built in place: no 230-byte copy on the (AVR) stack */
    if (type != LK_PID && type != LK_SOS && type != LK_RST && type != LK_SS)
        return LK_COEF_TYPE;
    need = lk_ctrl_vector_len(type, v, len);
    if (need == 0 || need != len)
        return LK_COEF_SIZE;
    for (i = 0; i < len; i++)
        if (!finite_f(v[i]))
            return LK_COEF_NOTFINITE;
    /* umin < umax: the last two values, except for PID (kp ki ad bd kb umin umax aw) */
    if (type == LK_PID ? !(v[5] < v[6]) : !(v[len - 2] < v[len - 1]))
        return LK_COEF_CLAMP;
    memset(tp, 0, sizeof *tp);
    tp->type = type;
    if (type == LK_PID) {
        lk_pid *p = &tp->c.pid;
        p->kp = v[0]; p->ki = v[1]; p->ad = v[2]; p->bd = v[3]; p->kb = v[4];
        p->umin = v[5]; p->umax = v[6];
        if (v[7] != 0.0f && v[7] != 1.0f && v[7] != 2.0f)
            return LK_COEF_TYPE;
        p->aw = (uint8_t)v[7];
        if (!(p->ad > -1.0f && p->ad < 1.0f))
            return LK_COEF_UNSTABLE;
    } else if (type == LK_SOS) {
        lk_sos *s = &tp->c.sos;
        s->n = (uint8_t)v[0];
        s->g = v[1];
        for (i = 0; i < s->n; i++) {
            const float *q = v + 2 + 5 * i;
            float den[3];
            s->b0[i] = q[0]; s->b1[i] = q[1]; s->b2[i] = q[2]; s->a1[i] = q[3]; s->a2[i] = q[4];
            den[0] = 1.0f; den[1] = q[3]; den[2] = q[4];
            if (!lk_poly_stable_int(den, 2))
                return LK_COEF_UNSTABLE;
        }
        s->umin = v[len - 2]; s->umax = v[len - 1];
    } else if (type == LK_RST) {
        lk_rst *r = &tp->c.rst;
        uint16_t k = 3;
        r->nr = (uint8_t)v[0]; r->ns = (uint8_t)v[1]; r->nt = (uint8_t)v[2];
        for (i = 0; i <= r->nr; i++) r->r[i] = v[k++];
        for (i = 1; i <= r->ns; i++) r->s[i] = v[k++];
        for (i = 0; i <= r->nt; i++) r->t[i] = v[k++];
        r->umin = v[k++]; r->umax = v[k];
        r->s[0] = 1.0f; /* S(q^-1) = 1 + s1 q^-1 + ...: checked in place (no copy on the stack) */
        if (!lk_poly_stable_int(r->s, r->ns))
            return LK_COEF_UNSTABLE;
    } else {
        lk_ss *s = &tp->c.ss;
        uint8_t n = (uint8_t)v[0];
        uint16_t k = 1;
        float cp[LK_MAX_SS + 1];
        s->n = n;
        for (i = 0; i < (uint16_t)(n * n); i++) s->Ad[i] = v[k++];
        for (i = 0; i < n; i++) s->Bd[i] = v[k++];
        for (i = 0; i < n; i++) s->Cd[i] = v[k++];
        for (i = 0; i < n; i++) s->K[i] = v[k++];
        s->ki = v[k++];
        for (i = 0; i < n; i++) s->L[i] = v[k++];
        s->umin = v[k++]; s->umax = v[k];
        /* observer error dynamics: eigenvalues of Ad - L Cd strictly inside the unit circle */
        charpoly(0, s, n, cp, tp->c.scratch.m); /* the scratch overlaps xh, z: reset below */
        if (!lk_schur_stable(cp, n))
            return LK_COEF_UNSTABLE;
    }
    lk_ctrl_reset(tp);
    return LK_COEF_OK;

}

void lk_ctrl_reset(lk_ctrl *c)
{
    switch (c->type) {
    case LK_PID:
        c->c.pid.I = c->c.pid.D = c->c.pid.e1 = c->c.pid.y1 = 0.0f;
        c->c.pid.first = 1;
        break;
    case LK_SOS:
        memset(c->c.sos.s1, 0, sizeof c->c.sos.s1);
        memset(c->c.sos.s2, 0, sizeof c->c.sos.s2);
        break;
    case LK_RST:
        memset(c->c.rst.rh, 0, sizeof c->c.rst.rh);
        memset(c->c.rst.yh, 0, sizeof c->c.rst.yh);
        memset(c->c.rst.uh, 0, sizeof c->c.rst.uh);
        break;
    case LK_SS:
        memset(c->c.ss.xh, 0, sizeof c->c.ss.xh);
        c->c.ss.z = 0.0f;
        break;
    default:
        break;
    }
}

LK_FAST static float step_pid(lk_pid *p, float r, float y, float *uout)
{
    float e, P, In, v, u;
    if (p->first) {
        p->y1 = y; /* bumpless start */
        p->first = 0;
    }
    e = r - y;
    P = p->kp * e;
    p->D = p->ad * p->D - p->bd * (y - p->y1);
    In = p->I + p->ki * (e + p->e1);
    v = P + In + p->D;
    u = clampf(v, p->umin, p->umax);
    if (p->aw == 1) {
        if (diff_f(u, v) && (v - u) * (p->ki * e) > 0.0f)
            In = p->I; /* conditional integration: hold the integrator */
    } else if (p->aw == 2) {
        In = In + p->kb * (u - v); /* back-calculation */
    }
    p->I = In;
    p->e1 = e;
    p->y1 = y;
    *uout = u;
    return v;
}

LK_FAST static float step_sos(lk_sos *s, float r, float y)
{
    float x = s->g * (r - y);
    uint8_t i;
    for (i = 0; i < s->n; i++) {
        float w = s->b0[i] * x + s->s1[i];
        s->s1[i] = s->b1[i] * x - s->a1[i] * w + s->s2[i];
        s->s2[i] = s->b2[i] * x - s->a2[i] * w;
        x = w;
    }
    return x;
}


/* sum c[0] x[0] + c[1] x[1] + ... + c[n-1] x[n-1], left to right (n >= 1). Starting from the
 * first product instead of 0.0f + first product gives the same float (0 + p == p; only the
 * sign of a zero sum can differ, and a zero's sign never reaches a nonzero result here). */
LK_HOT_INLINE float dotf(const float *c, const float *x, uint8_t n)
{
    float acc = c[0] * x[0];
    uint8_t i;
    for (i = 1; i < n; i++)
        acc = acc + c[i] * x[i];
    return acc;
}

/* h[n-1] = h[n-2], ..., h[1] = h[0]; h[0] = x: only the n entries the controller reads
 * (firmware/EXPORT.md §2: deg T, deg R, deg S of them) */
static void shift_in(float *h, uint8_t n, float x)
{
    float *p;
    if (n == 0)
        return;
    for (p = h + n - 1; p > h; p--)
        p[0] = p[-1];
    h[0] = x;
}

LK_FAST static float step_rst(lk_rst *c, float r, float y, float *uout)
{
    float ts, rs, v, u;
    uint8_t i;
    /* each sum accumulated left to right (firmware/EXPORT.md §2) */
    ts = c->t[0] * r;
    for (i = 1; i <= c->nt; i++)
        ts = ts + c->t[i] * c->rh[i - 1];
    rs = c->r[0] * y;
    for (i = 1; i <= c->nr; i++)
        rs = rs + c->r[i] * c->yh[i - 1];
    v = ts - rs;
    if (c->ns)
        v = v - dotf(c->s + 1, c->uh, c->ns);
    u = clampf(v, c->umin, c->umax);
    /* shift the histories; the clamped u enters the u history (anti-windup) */
    shift_in(c->rh, c->nt, r);
    shift_in(c->yh, c->nr, y);
    shift_in(c->uh, c->ns, u);
    *uout = u;
    return v;
}

LK_FAST static float step_ss(lk_ss *s, float r, float y, float *uout)
{
    float v, u, inn, e, xn[LK_MAX_SS];
    const float *row = s->Ad;
    uint8_t i, n = s->n;
    v = s->ki * s->z - dotf(s->K, s->xh, n);
    u = clampf(v, s->umin, s->umax);
    e = r - y;
    if (!(diff_f(u, v) && (v - u) * (s->ki * e) > 0.0f))
        s->z = s->z + e; /* conditional integration */
    inn = y - dotf(s->Cd, s->xh, n);
    for (i = 0; i < n; i++, row += n)
        xn[i] = (dotf(row, s->xh, n) + s->Bd[i] * u) + s->L[i] * inn;
    for (i = 0; i < n; i++)
        s->xh[i] = xn[i];
    *uout = u;
    return v;
}

/* One step of the controller: returns v, the output before the clamp, and writes the
 * clamped u.  u is v, umin or umax, so u is finite whenever v is (umin, umax are checked
 * finite at COMMIT): the guard tests v alone. */
LK_FAST float lk_ctrl_step(lk_ctrl *c, float r, float y, uint8_t *fault)
{
    float u, v;
    switch (c->type) {
    case LK_PID:
        v = step_pid(&c->c.pid, r, y, &u);
        break;
    case LK_SOS:
        v = step_sos(&c->c.sos, r, y);
        u = clampf(v, c->c.sos.umin, c->c.sos.umax);
        break;
    case LK_RST:
        v = step_rst(&c->c.rst, r, y, &u);
        break;
    case LK_SS:
        v = step_ss(&c->c.ss, r, y, &u);
        break;
    default:
        *fault = 0;
        return 0.0f;
    }
    /* guard: a non-finite output (or a non-finite value before the clamp, which the clamp
     * would hide) -> safe value 0, state reset, fault flag */
    if (!finite_f(v)) {
        float lo, hi;
        switch (c->type) {
        case LK_PID: lo = c->c.pid.umin; hi = c->c.pid.umax; break;
        case LK_SOS: lo = c->c.sos.umin; hi = c->c.sos.umax; break;
        case LK_RST: lo = c->c.rst.umin; hi = c->c.rst.umax; break;
        default: lo = c->c.ss.umin; hi = c->c.ss.umax; break;
        }
        lk_ctrl_reset(c);
        *fault = 1;
        return clampf(0.0f, lo, hi);
    }
    *fault = 0;
    return u;
}

static const char *const type_names[LK_NTYPES] = {"OPEN", "PID", "SOS", "RST", "SS"};

const char *lk_type_name(uint8_t type)
{
    return type < LK_NTYPES ? type_names[type] : "?";
}

int lk_type_from_name(const char *name)
{
    int i;
    for (i = 0; i < LK_NTYPES; i++)
        if (strcmp(name, type_names[i]) == 0)
            return i;
    return -1;
}
