/* labkit firmware core: command handler, watchdog and stream (see lk_dev.h, PROTOCOL.md).
 * Protocol 2: every line in both directions ends in "*HH" (CRC-8 of the text, upper-case
 * hex); COMMIT echoes the CRC-16 of the vector it committed; frames carry a 16-bit seq. */
#include "lk_dev.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define MSG_WATCHDOG 0x01u
#define MSG_NAN 0x02u
/* lk_dev.toolong: what is wrong with the line being received */
#define LK_RX_TOOLONG 0x01u
#define LK_RX_NUL 0x02u

static const char *const state_names[] = {"IDLE", "RUN", "SAFE"};
static const char *const fault_names[] = {"NONE", "WATCHDOG", "NAN"};

/* ---- small formatting helpers (no printf: it costs kilobytes of flash on the AVR) ---- */
typedef struct {
    char b[LK_REPLY_MAX];
    uint8_t n;
} lk_out;

/* the reply being composed: replies are built and queued by the main loop only, one at a
 * time, so one static buffer serves them all (on the AVR, RAM for the stack matters more) */
static lk_out txt;

/* room kept at the end of every line for its checksum "*HH" and the '\n' */
#define LK_OUT_MAX ((uint8_t)(sizeof txt.b - 4u))

static void out_s(lk_out *o, const char *s)
{
    while (*s && o->n < LK_OUT_MAX)
        o->b[o->n++] = *s++;
}

#define F(s) LK_FLASH_STR(s)

/* a string in flash (AVR) or in memory (elsewhere) */
static void out_p(lk_out *o, const char *s)
{
    unsigned char ch;
    while ((ch = LK_RD8(s)) != 0 && o->n < LK_OUT_MAX) {
        o->b[o->n++] = (char)ch;
        s++;
    }
}

static void out_u(lk_out *o, uint32_t v)
{
    char t[11];
    uint8_t k = 0;
    do {
        t[k++] = (char)('0' + (v % 10u));
        v /= 10u;
    } while (v && k < sizeof t);
    while (k && o->n < LK_OUT_MAX)
        o->b[o->n++] = t[--k];
}

/* one upper-case hex digit (computed: a table would sit in the AVR's RAM) */
static char hexdig(unsigned v)
{
    v &= 0xFu;
    return (char)(v < 10u ? '0' + v : 'A' + (v - 10u));
}

static void out_hex16(lk_out *o, uint16_t v)
{
    int i;
    for (i = 12; i >= 0; i -= 4)
        if (o->n < LK_OUT_MAX)
            o->b[o->n++] = hexdig((unsigned)(v >> i));
}

/* the line's checksum and terminator, then into the TX ring */
static void send(lk_dev *d, lk_out *o)
{
    uint8_t c = lk_crc8_str(o->b, o->n);
    o->b[o->n++] = '*';
    o->b[o->n++] = hexdig((unsigned)c >> 4);
    o->b[o->n++] = hexdig(c);
    o->b[o->n++] = '\n';
    while (!lk_tx_put_line(&d->tx, o->b, o->n)) {
        /* the UART interrupt drains the ring; only a huge burst of replies waits here */
        if (d->kick)
            d->kick(d->kick_arg);
    }
    if (d->kick)
        d->kick(d->kick_arg);
}

/* a: flash string, b: memory string or 0 */
static void reply2(lk_dev *d, const char *a, const char *b)
{
    lk_out *o = &txt;
    o->n = 0;
    out_p(o, a);
    if (b) {
        out_p(o, F(" "));
        out_s(o, b);
    }
    send(d, o);
}

/* code, text: flash strings */
static void err(lk_dev *d, const char *code, const char *text)
{
    lk_out *o = &txt;
    o->n = 0;
    out_p(o, F("ERR "));
    out_p(o, code);
    out_p(o, F(" "));
    out_p(o, text);
    send(d, o);
}

/* ---- parsing ---- */
/* A hexadecimal float "[-]0xH.HHHHHHp[+-]E" (C99 %a, Python float.hex()): exact, whatever
 * the C library's strtod rounds (avr-libc's decimal strtod can miss by one ulp). At most 7
 * hex digits; the value must be a float32 exactly, else 0. */
LK_NOINLINE static int parse_hexfloat(const char *s, float *out)
{
    uint32_t m = 0;
    int e = 0, neg = 0, esign = 1, nd = 0, frac = 0, ex = 0, ne = 0;
    float f;
    if (*s == '-' || *s == '+')
        neg = *s++ == '-';
    if (s[0] != '0' || (s[1] != 'x' && s[1] != 'X'))
        return 0;
    for (s += 2; *s && *s != 'p' && *s != 'P'; s++) {
        int h;
        if (*s == '.' && !frac) {
            frac = 1;
            continue;
        }
        h = (*s >= '0' && *s <= '9') ? *s - '0' : (*s >= 'a' && *s <= 'f') ? *s - 'a' + 10
            : (*s >= 'A' && *s <= 'F') ? *s - 'A' + 10 : -1;
        if (h < 0 || ++nd > 7)
            return 0;
        m = (m << 4) | (uint32_t)h;
        if (frac)
            e -= 4;
    }
    if (!nd || (*s != 'p' && *s != 'P'))
        return 0;
    s++;
    if (*s == '-' || *s == '+')
        esign = *s++ == '-' ? -1 : 1;
    for (; *s >= '0' && *s <= '9'; s++, ne++)
        if ((ex = ex * 10 + (*s - '0')) > 400)
            return 0;
    if (!ne || *s)
        return 0;
    e += esign * ex;
    while (m && !(m & 1u)) { /* the significant bits only: at most 24 for a float32 */
        m >>= 1;
        e++;
    }
    if (m > 0xFFFFFFul) /* (on the AVR double is float: (double)m would round silently) */
        return 0;
    f = (float)ldexp((double)m, e);
    if (m && (f == 0.0f || ldexp((double)f, -e) != (double)m || f - f != 0.0f))
        return 0; /* under/overflow or not a float32 */
    *out = neg ? -f : f;
    return 1;
}

static int parse_float(const char *s, float *out)
{
    char *end;
    double v;
    long l;
    const char *h = (*s == '-' || *s == '+') ? s + 1 : s;
    if (h[0] == '0' && (h[1] == 'x' || h[1] == 'X')) /* hex: exact or refused, never */
        return parse_hexfloat(s, out);                /* rounded by a C library strtod */
    /* a plain integer of at most 7 digits: exact through long (strtod need not be) */
    l = strtol(s, &end, 10);
    if (end != s && *end == '\0' && l > -10000000L && l < 10000000L) {
        *out = (float)l;
        return 1;
    }
    v = strtod(s, &end);
    if (end == s || *end != '\0')
        return 0;
    *out = (float)v;
    return 1;
}

static int parse_long(const char *s, long *out)
{
    char *end;
    long v = strtol(s, &end, 10);
    if (end == s || *end != '\0')
        return 0;
    *out = v;
    return 1;
}

static int finite_f(float x)
{
    volatile float d = x - x;
    return x == x && d == 0.0f;
}

static float clampf(float v, float lo, float hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* the bits of a float32, in hex (bit-exactness reports) */
static void out_x(lk_out *o, float f)
{
    static const char hx[] = "0123456789abcdef";
    union {
        float f;
        uint32_t u;
    } b;
    int i;
    b.f = f;
    out_p(o, F("0x"));
    for (i = 28; i >= 0; i -= 4)
        if (o->n < LK_OUT_MAX)
            o->b[o->n++] = hx[(b.u >> i) & 0xFu];
}

/* ---- init ---- */
static float rd(const lk_defaults *g, const float *p)
{
    return g->read ? g->read(p) : *p;
}

/* Copy the header's parameter vector into the shadow buffer (it may live in flash). */
static int load_defaults(lk_dev *d)
{
    const lk_defaults *g = d->defs;
    uint16_t i;
    if (!g || !g->params || g->nparams == 0 || g->nparams > LK_SHADOW_N)
        return 0;
    for (i = 0; i < g->nparams; i++)
        d->shadow[i] = rd(g, g->params + i);
    d->shadow_len = 0;
    memset(d->shadow_set, 0, sizeof d->shadow_set);
    return 1;
}

/* 1 when the controller's clamp umin..umax lies within the board's actuator range: its
 * output then needs no second clamp in lk_dev_step */
static uint8_t clamp_inside(const lk_ctrl *c, const lk_board *b)
{
    float lo, hi;
    switch (c->type) {
    case LK_PID: lo = c->c.pid.umin; hi = c->c.pid.umax; break;
    case LK_SOS: lo = c->c.sos.umin; hi = c->c.sos.umax; break;
    case LK_RST: lo = c->c.rst.umin; hi = c->c.rst.umax; break;
    case LK_SS: lo = c->c.ss.umin; hi = c->c.ss.umax; break;
    default: return 0;
    }
    return (uint8_t)(lo >= b->umin && hi <= b->umax);
}

static void set_wd(lk_dev *d, uint16_t ms)
{
    uint32_t lim = ((uint32_t)ms * d->board->rate + 999u) / 1000u;
    LK_CRIT_BEGIN();
    d->wd_ms = ms;
    d->wd_limit = lim;
    LK_CRIT_END();
}

void lk_dev_init(lk_dev *d, const lk_board *b, const lk_defaults *defs,
                 void (*kick)(void *arg), void *kick_arg)
{
    memset(d, 0, sizeof *d);
    d->board = b;
    d->defs = defs;
    d->kick = kick;
    d->kick_arg = kick_arg;
    lk_tx_init(&d->tx);
    d->state = LK_IDLE;
    d->mode = LK_OPEN;
    d->fault = LK_FAULT_NONE;
    set_wd(d, LK_WD_DEFAULT_MS);
    /* the controller of the generated header, if it validates */
    if (load_defaults(d) &&
        lk_ctrl_init(&d->slot[0], defs->type, d->shadow, defs->nparams) == LK_COEF_OK) {
        d->active = 0;
        d->have_coef = 1;
        d->slot_crc[0] = lk_crc16_floats(d->shadow, defs->nparams);
        d->slot_n[0] = defs->nparams;
        d->slot_inside[0] = clamp_inside(&d->slot[0], b);
        d->mode = defs->type;
    }
}

void lk_dev_boot(lk_dev *d)
{
    lk_out *o = &txt;
    o->n = 0;
    out_p(o, F("# labkit-fw " LK_FW_VERSION " proto="));
    out_u(o, LK_PROTO_VERSION);
    out_p(o, F(" boot"));
    send(d, o);
}

/* ---- commands ---- */
#define MAXTOK 12

LK_NOINLINE static int cmd_p(lk_dev *d, char **tok, uint8_t nt)
{
    long i;
    float v;
    uint8_t k, n = (uint8_t)(nt - 2), nonfinite = 0;
    lk_out *o = &txt;
    if (nt < 3 || !parse_long(tok[1], &i))
        return err(d, F("SYNTAX"), F("usage: P index v1 v2 ...")), 0;
    /* the index range-checked before any arithmetic on it (a long may hold LONG_MAX) */
    if (i < 0 || i > (long)LK_SHADOW_N || (long)n > (long)LK_SHADOW_N - i)
        return err(d, F("RANGE"), F("index outside the 64-value buffer")), 0;
    /* all or nothing: every value is checked before any is written (parsed twice rather
     * than held in an array: the AVR's stack is small) */
    for (k = 0; k < n; k++) {
        if (!parse_float(tok[2 + k], &v))
            return err(d, F("SYNTAX"), F("value is not a number")), 0;
        nonfinite |= (uint8_t)!finite_f(v);
    }
    if (nonfinite)
        return err(d, F("RANGE"), F("value is not finite")), 0;
    for (k = 0; k < n; k++) {
        parse_float(tok[2 + k], &d->shadow[i + k]);
        d->shadow_set[(i + k) >> 3] |= (uint8_t)(1u << ((i + k) & 7u));
    }
    if ((uint16_t)(i + n) > d->shadow_len)
        d->shadow_len = (uint16_t)(i + n);
    o->n = 0;
    out_p(o, F("OK P "));
    out_u(o, (uint32_t)i);
    out_p(o, F(" "));
    out_u(o, n);
    send(d, o);
    return 1;
}

static int cmd_commit(lk_dev *d, const char *name)
{
    int type = lk_type_from_name(name);
    uint8_t staging;
    uint16_t k, len = d->shadow_len;
    uint8_t complete = 1;
    enum lk_coef_err e;
    if (type <= LK_OPEN)
        return err(d, F("SYNTAX"), F("usage: COMMIT PID|SOS|RST|SS")), 0;
    if (d->state == LK_RUN && type != d->mode)
        return err(d, F("STATE"), F("COMMIT of another type while RUN")), 0;
    for (k = 0; k < len; k++)
        if (!(d->shadow_set[k >> 3] & (1u << (k & 7u))))
            complete = 0;
    d->shadow_len = 0; /* the next upload starts afresh, whatever the outcome */
    memset(d->shadow_set, 0, sizeof d->shadow_set);
    if (!complete) /* a slot below the extent was not written: stale values, refuse */
        return err(d, F("BADCOEF"), F("values missing")), 0;
    staging = (uint8_t)(d->active ^ 1u);
    e = lk_ctrl_init(&d->slot[staging], (uint8_t)type, d->shadow, len);
    switch (e) {
    case LK_COEF_OK:
        break;
    case LK_COEF_SIZE:
        return err(d, F("BADCOEF"), F("wrong size")), 0;
    case LK_COEF_NOTFINITE:
        return err(d, F("BADCOEF"), F("not finite")), 0;
    case LK_COEF_UNSTABLE:
        return err(d, F("BADCOEF"), F("unstable")), 0;
    case LK_COEF_CLAMP:
        return err(d, F("BADCOEF"), F("bad clamp limits")), 0;
    default:
        return err(d, F("BADCOEF"), F("bad option value")), 0;
    }
    d->slot_crc[staging] = lk_crc16_floats(d->shadow, len);
    d->slot_n[staging] = len;
    d->slot_inside[staging] = clamp_inside(&d->slot[staging], d->board);
    if (d->state == LK_RUN) {
        /* a run-time update is staged, not used: the host compares the echo with what it
         * sent and swaps it in with SWAP crc (a CRC-8 that let a damaged value through
         * never reaches the running loop) */
        d->staged = 1;
    } else {
        /* the swap: one byte, read once per sample by the control ISR */
        d->active = staging;
        d->have_coef = 1;
        d->staged = 0;
    }
    /* the echo: what was committed, for the host to compare with what it sent */
    {
        lk_out *o = &txt;
        o->n = 0;
        out_p(o, F("OK COMMIT "));
        out_s(o, lk_type_name((uint8_t)type));
        out_p(o, F(" n="));
        out_u(o, len);
        out_p(o, F(" crc="));
        out_hex16(o, d->slot_crc[staging]);
        send(d, o);
    }
    return 1;
}

/* SWAP XXXX: use the run-time update staged by COMMIT while RUN, whose echo (CRC-16) the
 * host verified, from the next sample. Idempotent: the controller already active with that
 * CRC answers OK too (a resend after a lost reply). */
static int cmd_swap(lk_dev *d, const char *hex)
{
    uint16_t crc = 0;
    uint8_t k, staging = (uint8_t)(d->active ^ 1u);
    lk_out *o = &txt;
    for (k = 0; k < 4; k++) {
        char ch = hex[k];
        int h = (ch >= '0' && ch <= '9') ? ch - '0' : (ch >= 'A' && ch <= 'F') ? ch - 'A' + 10 : -1;
        if (h < 0)
            return err(d, F("SYNTAX"), F("usage: SWAP XXXX (the COMMIT echo's crc)")), 0;
        crc = (uint16_t)((crc << 4) | (uint16_t)h);
    }
    if (hex[4] != '\0')
        return err(d, F("SYNTAX"), F("usage: SWAP XXXX (the COMMIT echo's crc)")), 0;
    if (d->staged && d->slot_crc[staging] == crc) {
        d->active = staging; /* one byte, read once per sample by the control ISR */
        d->have_coef = 1;
        d->staged = 0;
    } else if (!(d->have_coef && d->slot_crc[d->active] == crc)) {
        return err(d, F("STATE"), F("no staged update with that crc: COMMIT while RUN first")), 0;
    }
    o->n = 0;
    out_p(o, F("OK SWAP "));
    out_hex16(o, crc);
    send(d, o);
    return 1;
}

static int cmd_selftest(lk_dev *d)
{
    const lk_defaults *g = d->defs;
    lk_ctrl *c = &d->slot[d->active ^ 1u]; /* the staging slot: unused by the ISR */
    d->staged = 0;                          /* (a staged update is overwritten) */
    uint16_t k;
    uint8_t fault;
    lk_out *o = &txt;
    o->n = 0;
    /* (the header's vector is staged through the shadow buffer: a partial upload is lost) */
    if (!load_defaults(d) || !g->gn || !g->gr || !g->gy || !g->gu ||
        lk_ctrl_init(c, g->type, d->shadow, g->nparams) != LK_COEF_OK) {
        err(d, F("SELFTEST"), F("no valid controller and golden vector in labkit_params.h"));
        return 0;
    }
    for (k = 0; k < g->gn; k++) {
        float u = lk_ctrl_step(c, rd(g, g->gr + k), rd(g, g->gy + k), &fault);
        if (!(u == rd(g, g->gu + k))) {
            out_p(o, F("ERR SELFTEST fail k="));
            out_u(o, k);
            out_p(o, F(" got="));
            out_x(o, u);
            out_p(o, F(" want="));
            out_x(o, rd(g, g->gu + k));
            send(d, o);
            return 0;
        }
    }
    out_p(o, F("OK SELFTEST pass n="));
    out_u(o, g->gn);
    send(d, o);
    return 1;
}

static void cmd_status(lk_dev *d)
{
    lk_out *o = &txt;
    uint8_t state, mode, fault, act, have;
    uint16_t wd, ovr, seq;
    LK_CRIT_BEGIN();
    state = d->state; mode = d->mode; fault = d->fault; seq = d->seq;
    wd = d->wd_ms; ovr = d->ovr;
    LK_CRIT_END();
    act = d->active; /* written by the main loop only (COMMIT) */
    have = d->have_coef;
    o->n = 0;
    out_p(o, F("OK STATUS state="));
    out_s(o, state_names[state]);
    out_p(o, F(" mode="));
    out_s(o, lk_type_name(mode));
    out_p(o, F(" fault="));
    out_s(o, fault_names[fault]);
    out_p(o, F(" wd="));
    out_u(o, wd);
    out_p(o, F(" seq="));
    out_u(o, seq);
    out_p(o, F(" ovr="));
    out_u(o, ovr);
    /* the committed controller: type, length and CRC-16 of its vector (PROTOCOL.md s. 1) */
    out_p(o, F(" coef="));
    if (have) {
        out_s(o, lk_type_name(d->slot[act].type));
        out_p(o, F(" n="));
        out_u(o, d->slot_n[act]);
        out_p(o, F(" crc="));
        out_hex16(o, d->slot_crc[act]);
    } else {
        out_p(o, F("NONE"));
    }
    send(d, o);
}

static void cmd_ver(lk_dev *d)
{
    lk_out *o = &txt;
    o->n = 0;
    out_p(o, F("OK VER fw=" LK_FW_VERSION " proto="));
    out_u(o, LK_PROTO_VERSION);
    out_p(o, F(" target="));
    out_s(o, d->board->target);
    out_p(o, F(" rate="));
    out_u(o, d->board->rate);
    out_p(o, F(" adc="));
    out_s(o, d->board->adc);
    out_p(o, F(" pwm="));
    out_s(o, d->board->pwm);
    out_p(o, F(" baud="));
    out_u(o, d->board->baud);
    send(d, o);
}

/* Returns 1 when the command was valid and acted on (it feeds the watchdog). */
static int dispatch(lk_dev *d, char **tok, uint8_t nt)
{
    const char *c = tok[0];
    float v;
    long l;
    if (LK_STREQ(c, "P"))
        return cmd_p(d, tok, nt);
    if (LK_STREQ(c, "VER?") || LK_STREQ(c, "STATUS?") || LK_STREQ(c, "PING") ||
        LK_STREQ(c, "START") || LK_STREQ(c, "STOP") || LK_STREQ(c, "CLEAR") ||
        LK_STREQ(c, "SELFTEST") || LK_STREQ(c, "ABORT")) {
        if (nt != 1)
            return err(d, F("SYNTAX"), F("no arguments expected")), 0;
        if (c[0] == 'V') {
            cmd_ver(d);
        } else if (c[0] == 'P') {
            reply2(d, F("OK PING"), 0);
        } else if (LK_STREQ(c, "STATUS?")) {
            cmd_status(d);
        } else if (LK_STREQ(c, "START")) {
            if (d->state == LK_SAFE)
                return err(d, F("STATE"), F("in SAFE: CLEAR the fault first")), 0;
            if (d->state == LK_RUN)
                return err(d, F("STATE"), F("already running")), 0;
            if (d->mode != LK_OPEN && !(d->ext_type && d->mode == d->ext_type) &&
                (!d->have_coef || d->slot[d->active].type != d->mode)) {
                lk_out *o = &txt;
                o->n = 0;
                out_p(o, F("ERR STATE no "));
                out_s(o, lk_type_name(d->mode));
                out_p(o, F(" coefficients: P + COMMIT first"));
                send(d, o);
                return 0;
            }
            lk_ctrl_reset(&d->slot[d->active]);
            d->staged = 0;
            LK_CRIT_BEGIN();
            d->seq = 0;
            d->wd_ticks = 0;
            d->wd_feed = 0;
            d->first_step = 1;
            d->state = LK_RUN;
            LK_CRIT_END();
            reply2(d, F("OK START"), 0);
        } else if (LK_STREQ(c, "STOP")) {
            LK_CRIT_BEGIN();
            if (d->state == LK_RUN)
                d->state = LK_IDLE;
            d->uopen = 0.0f;
            d->staged = 0; /* an update never swapped in is dropped */
            LK_CRIT_END();
            reply2(d, F("OK STOP"), 0);
        } else if (LK_STREQ(c, "ABORT")) {
            /* forget a partial upload (P without its COMMIT): the next one starts afresh */
            d->shadow_len = 0;
            memset(d->shadow_set, 0, sizeof d->shadow_set);
            reply2(d, F("OK ABORT"), 0);
        } else if (LK_STREQ(c, "CLEAR")) {
            LK_CRIT_BEGIN();
            if (d->state == LK_SAFE)
                d->state = LK_IDLE;
            d->fault = LK_FAULT_NONE;
            LK_CRIT_END();
            reply2(d, F("OK CLEAR"), 0);
        } else {
            return cmd_selftest(d);
        }
        return 1;
    }
    if (LK_STREQ(c, "MODE") || LK_STREQ(c, "COMMIT") || LK_STREQ(c, "REF") ||
        LK_STREQ(c, "U") || LK_STREQ(c, "WD") || LK_STREQ(c, "SWAP")) {
        if (nt != 2)
            return err(d, F("SYNTAX"), F("one argument expected")), 0;
        if (c[0] == 'S')
            return cmd_swap(d, tok[1]);
        if (c[0] == 'M') {
            int m = lk_type_from_name(tok[1]);
            if (m < 0)
                return err(d, F("SYNTAX"), F("usage: MODE OPEN|PID|SOS|RST|SS")), 0;
            if (d->state != LK_IDLE)
                return err(d, F("STATE"), F("MODE only in IDLE")), 0;
            d->mode = (uint8_t)m;
            reply2(d, F("OK MODE"), tok[1]);
            return 1;
        }
        if (c[0] == 'C')
            return cmd_commit(d, tok[1]);
        if (c[0] == 'W') {
            lk_out *o = &txt;
            if (!parse_long(tok[1], &l))
                return err(d, F("SYNTAX"), F("usage: WD ms")), 0;
            if (l < (long)LK_WD_MIN_MS || l > (long)LK_WD_MAX_MS)
                return err(d, F("RANGE"), F("watchdog time must be 50..60000 ms")), 0;
            set_wd(d, (uint16_t)l);
            o->n = 0;
            out_p(o, F("OK WD "));
            out_u(o, (uint32_t)l);
            send(d, o);
            return 1;
        }
        if (!parse_float(tok[1], &v))
            return err(d, F("SYNTAX"), F("value is not a number")), 0;
        if (!finite_f(v))
            return err(d, F("RANGE"), F("value is not finite")), 0;
        if (c[0] == 'R') {
            int16_t mv = lk_millivolts(v); /* once here, not in every frame */
            int16_t q = 0;
            if (d->ext_type) { /* Q15 of the input full scale, rounded, saturated */
                float x = floorf(v * d->q15_rscale + 0.5f);
                q = x >= 32767.0f ? 32767 : x <= -32768.0f ? -32768 : (int16_t)x;
            }
            LK_CRIT_BEGIN();
            d->ref = v;
            d->ref_mv = mv;
            d->ref_q15 = q;
            LK_CRIT_END();
            reply2(d, F("OK REF"), 0);
        } else {
            v = clampf(v, d->board->umin, d->board->umax);
            LK_CRIT_BEGIN();
            d->uopen = v;
            LK_CRIT_END();
            reply2(d, F("OK U"), 0);
        }
        return 1;
    }
    err(d, F("UNKNOWN"), F("unknown command"));
    return 0;
}

void lk_dev_command(lk_dev *d, char *line)
{
    char *tok[MAXTOK];
    uint8_t nt = 0, textlen = 0;
    char *p = line;
    size_t len = strlen(line);
    if (len >= LK_LINE_MAX) { /* (lk_dev_rx never passes one: a caller of the host tests) */
        err(d, F("TOOLONG"), F("line longer than 96 characters"));
        return;
    }
    /* the checksum first: a line that does not carry its own is never acted on (one
     * exception, read-only: a bare "VER?", so a terminal or an older host can identify
     * the board) */
    if (lk_line_check(line, (uint8_t)len, &textlen)) {
        line[textlen] = '\0';
    } else if (!LK_STREQ(line, "VER?")) {
        err(d, F("CRC"), F("bad or missing checksum (TEXT*HH, HH = CRC-8 of TEXT)"));
        return;
    }
    for (; *p; p++)
        if ((unsigned char)*p < 0x20u || (unsigned char)*p > 0x7Eu) {
            err(d, F("SYNTAX"), F("non-printable byte"));
            return;
        }
    p = line;
    while (*p) {
        while (*p == ' ')
            *p++ = '\0';
        if (!*p)
            break;
        if (nt == MAXTOK) {
            err(d, F("SYNTAX"), F("too many arguments"));
            return;
        }
        tok[nt++] = p;
        while (*p && *p != ' ')
            p++;
    }
    if (nt == 0) {
        err(d, F("SYNTAX"), F("empty line"));
        return;
    }
    if (dispatch(d, tok, nt))
        d->wd_feed = 1; /* a valid command feeds the watchdog (read by the control ISR) */
}

void lk_dev_rx(lk_dev *d, uint8_t c)
{
    if (c == '\n') {
        if (d->toolong & LK_RX_TOOLONG) {
            err(d, F("TOOLONG"), F("line longer than 96 characters"));
        } else if (d->toolong & LK_RX_NUL) { /* a C string would end at it: never valid */
            err(d, F("CRC"), F("bad or missing checksum (TEXT*HH, HH = CRC-8 of TEXT)"));
        } else {
            if (d->len && d->line[d->len - 1] == '\r')
                d->len--;
            d->line[d->len] = '\0';
            lk_dev_command(d, d->line);
        }
        d->len = 0;
        d->toolong = 0;
        return;
    }
    if (d->toolong & LK_RX_TOOLONG)
        return;
    if (d->len >= LK_LINE_MAX - 1u) { /* no room left for the '\n' within 96 characters */
        d->toolong |= LK_RX_TOOLONG;
        return;
    }
    if (c == 0u)
        d->toolong |= LK_RX_NUL;
    d->line[d->len++] = (char)c;
}

void lk_dev_poll(lk_dev *d)
{
    uint8_t m;
    LK_CRIT_BEGIN();
    m = d->msg;
    d->msg = 0;
    LK_CRIT_END();
    if (m & MSG_WATCHDOG)
        reply2(d, F("# FAULT WATCHDOG"), 0);
    if (m & MSG_NAN)
        reply2(d, F("# FAULT NAN"), 0);
}

/* ---- control ISR side ---- */
void lk_dev_set_q15(lk_dev *d, uint8_t type, float y_fs)
{
    d->ext_type = type;
    d->q15_rscale = 32768.0f / y_fs;
    d->mode = type;
}

uint8_t lk_dev_begin(lk_dev *d)
{
    uint8_t t = d->tick, first = 0;
    d->running_step = 0;
    if (d->wd_feed) {
        d->wd_ticks = 0;
        d->wd_feed = 0;
    }
    if (d->state != LK_RUN)
        return 0;
    if (d->first_step) {
        d->last_tick = (uint8_t)((t - 1u) & 0xFFu);
        d->seq_step = 0xFFFFu; /* the first step is period 0 */
        d->first_step = 0;
        first = 1;
    }
    {
        uint8_t dt = (uint8_t)((t - d->last_tick) & 0xFFu); /* periods, skipped ones included */
        d->seq_step = (uint16_t)((d->seq_step + dt) & 0xFFFFu);
        d->wd_ticks += dt;
    }
    d->last_tick = t;
    if (d->wd_ticks > d->wd_limit) {
        d->state = LK_SAFE;
        d->fault = LK_FAULT_WATCHDOG;
        d->msg |= MSG_WATCHDOG;
        return 0;
    }
    d->r_step = d->ref;
    d->r_step_mv = d->ref_mv;
    d->r_step_q15 = d->ref_q15;
    d->running_step = 1;
    return (uint8_t)(1u + first);
}

float lk_dev_step(lk_dev *d, float y)
{
    const lk_board *b = d->board;
    float u;
    if (!lk_dev_begin(d))
        return b->usafe;
    d->y_step = y;
    if (d->mode == LK_OPEN) {
        u = d->uopen; /* clamped by the U command */
    } else {
        uint8_t fault = 0, a = d->active;
        u = lk_ctrl_step(&d->slot[a], d->r_step, y, &fault);
        if (fault) {
            d->state = LK_SAFE;
            d->fault = LK_FAULT_NAN;
            d->msg |= MSG_NAN;
            d->running_step = 0;
            return b->usafe;
        }
        if (!d->slot_inside[a]) /* the controller's own clamp is wider than the board */
            u = clampf(u, b->umin, b->umax);
    }
    return u;
}

void lk_dev_post(lk_dev *d, float u_applied)
{
    if (d->running_step)
        lk_dev_post_mv(d, lk_millivolts(d->y_step), lk_millivolts(u_applied));
}

void lk_dev_post_mv(lk_dev *d, int16_t y_mv, int16_t u_mv)
{
    uint8_t f[LK_FRAME_LEN];
    if (!d->running_step)
        return;
    lk_frame_encode_mv(f, d->seq_step, d->r_step_mv, y_mv, u_mv);
    /* a dropped frame or a skipped period leaves a gap in seq: the host counts it as lost */
    d->seq = (uint16_t)((d->seq_step + 1u) & 0xFFFFu);
    lk_tx_put_frame(&d->tx, f);
    if (d->kick)
        d->kick(d->kick_arg);
}

void lk_dev_tick(lk_dev *d)
{
    d->tick = (uint8_t)((d->tick + 1u) & 0xFFu);
}

void lk_dev_overrun(lk_dev *d)
{
    d->ovr++;
}
