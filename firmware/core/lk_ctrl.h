/* labkit firmware core: float32 controllers (PID, SOS, RST, SS observer).
 *
 * Each controller is one struct holding its coefficients and its state, an init (from the
 * parameter vector of firmware/PROTOCOL.md section 3, validated: finite, right size, stable,
 * umin < umax), a reset of the state and a step u = f(r, y).  The arithmetic is written in
 * exactly the order of PROTOCOL.md so that the C core compiled with -ffp-contract=off and the
 * numpy-float32 reference labkit.controllers agree bit for bit.
 *
 * Portable C99, no hardware, no dynamic memory.
 */
#ifndef LK_CTRL_H
#define LK_CTRL_H

#include <stddef.h>
#include <stdint.h>

#include "lk_config.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Controller types; the numbers are what LK_CTRL_TYPE in labkit_params.h holds. */
enum lk_type { LK_OPEN = 0, LK_PID = 1, LK_SOS = 2, LK_RST = 3, LK_SS = 4, LK_NTYPES = 5 };

/* Result of validation (lk_ctrl_init). */
enum lk_coef_err {
    LK_COEF_OK = 0,
    LK_COEF_SIZE,     /* wrong number of values / bad order field */
    LK_COEF_NOTFINITE,/* NaN or Inf among the values */
    LK_COEF_UNSTABLE, /* poles outside the unit circle */
    LK_COEF_CLAMP,    /* umin >= umax */
    LK_COEF_TYPE      /* unknown type or bad option value */
};

typedef struct {
    float kp, ki, ad, bd, kb, umin, umax;
    uint8_t aw; /* 0 none, 1 conditional integration, 2 back-calculation */
    float I, D, e1, y1;
    uint8_t first;
} lk_pid;

typedef struct {
    uint8_t n;
    float g;
    float b0[LK_MAX_SOS], b1[LK_MAX_SOS], b2[LK_MAX_SOS], a1[LK_MAX_SOS], a2[LK_MAX_SOS];
    float s1[LK_MAX_SOS], s2[LK_MAX_SOS];
    float umin, umax;
} lk_sos;

typedef struct {
    uint8_t nr, ns, nt;
    float r[LK_MAX_RST + 1], s[LK_MAX_RST + 1], t[LK_MAX_RST + 1]; /* s[0] unused (s0 = 1) */
    float rh[LK_MAX_RST], yh[LK_MAX_RST], uh[LK_MAX_RST]; /* [k-1], [k-2], ... */
    float umin, umax;
} lk_rst;

typedef struct {
    uint8_t n;
    float Ad[LK_MAX_SS * LK_MAX_SS], Bd[LK_MAX_SS], Cd[LK_MAX_SS], K[LK_MAX_SS], L[LK_MAX_SS];
    float ki, umin, umax;
    float xh[LK_MAX_SS], z;
} lk_ss;

typedef struct {
    uint8_t type; /* enum lk_type */
    union {
        lk_pid pid;
        lk_sos sos;
        lk_rst rst;
        lk_ss ss;
        /* COMMIT's scratch for the observer check (Faddeev-LeVerrier's n x n matrix): from
         * lk_ss.xh on, the state that the reset then clears, and the room lk_rst leaves
         * after lk_ss: 64 bytes that are not on the stack (lk_ctrl.c checks the size) */
        struct {
            uint8_t skip[offsetof(lk_ss, xh)];
            float m[LK_MAX_SS * LK_MAX_SS];
        } scratch;
    } c;
} lk_ctrl;

/* Number of values a parameter vector of this type must have, given its first values
 * (the order fields n / nr ns nt); 0 when the order fields are invalid or missing. */
uint16_t lk_ctrl_vector_len(uint8_t type, const float *v, uint16_t avail);

/* Validate the vector v[0..len) as a `type` controller and load it into c (state reset).
 * c is built in place: when the result is not LK_COEF_OK its content is undefined (the
 * device only ever loads into the staging slot, never into the one the ISR runs). */
enum lk_coef_err lk_ctrl_init(lk_ctrl *c, uint8_t type, const float *v, uint16_t len);

/* Reset the controller state (what START does). */
void lk_ctrl_reset(lk_ctrl *c);

/* One control step. Returns u; *fault is set to 1 when the guard fired (the output before
 * the clamp was NaN/Inf: u := 0 clamped, and the state was reset), else 0.  The clamp
 * umin..umax is applied. */
float lk_ctrl_step(lk_ctrl *c, float r, float y, uint8_t *fault);

/* Stability helpers (exposed for the host tests).
 * lk_schur_stable: 1 when every root of a[0] z^n + a[1] z^(n-1) + ... + a[n] (a[0] != 0) lies
 * strictly inside the unit circle (Schur-Cohn / Jury step-down test).
 * lk_poly_stable_int: same, but one root at z = 1 (an integrator) is allowed.
 * lk_charpoly: characteristic polynomial det(zI - M) of the n x n row-major matrix M,
 * c[0] = 1, c[1..n] (Faddeev-LeVerrier). */
int lk_schur_stable(const float *a, uint8_t n);
int lk_poly_stable_int(const float *a, uint8_t n);
void lk_charpoly(const float *M, uint8_t n, float *c);

const char *lk_type_name(uint8_t type);
int lk_type_from_name(const char *name); /* -1 when unknown */

#ifdef __cplusplus
}
#endif

#endif
