/* labkit firmware core: the device — command handler, controller slots, watchdog, stream.
 *
 * Hardware-free.  A target provides:
 *   - an lk_board (target name, control rate, converter ranges, actuator range, safe value);
 *   - the defaults from the generated header labkit_params.h (an lk_defaults);
 *   - a kick() hook that enables its UART transmit interrupt, whose handler sends the bytes
 *     returned by lk_tx_next(&dev.tx);
 * and calls, from the main loop, lk_dev_rx() for every received byte and lk_dev_poll();
 * from the timer ISR, lk_dev_tick() every period (and lk_dev_overrun() when it cannot start
 * the step because the previous one still runs); from the control ISR,
 * u = lk_dev_step(&dev, y), writes u to the actuator, then lk_dev_post(&dev, u_applied)
 * (or lk_dev_post_mv(&dev, y_mv, u_mv) with y and the applied u already in millivolts, by
 * integer arithmetic from the converter codes: the AVR's stream path, no float).
 * A frame's seq is its period index since START (mod 65536), so a skipped period shows as a
 * lost frame on the host, and the watchdog counts periods, not steps.
 * Every command line carries its "*HH" checksum (CRC-8 of the text); a line without a valid
 * one gets ERR CRC and is never acted on. Every reply carries one too.
 * Protocol: firmware/PROTOCOL.md (protocol 2).
 */
#ifndef LK_DEV_H
#define LK_DEV_H

#include <stdint.h>

#include "lk_config.h"
#include "lk_ctrl.h"
#include "lk_link.h"

#ifdef __cplusplus
extern "C" {
#endif

enum lk_state { LK_IDLE = 0, LK_RUN = 1, LK_SAFE = 2 };
enum lk_fault { LK_FAULT_NONE = 0, LK_FAULT_WATCHDOG = 1, LK_FAULT_NAN = 2 };

typedef struct {
    const char *target; /* "avr", "f28335", "host" */
    uint16_t rate;      /* control rate [Hz] */
    const char *adc;    /* "bits,min_V,max_V" as VER? prints it */
    const char *pwm;
    float umin, umax;   /* actuator range [V] */
    float usafe;        /* safe output [V] */
    uint32_t baud;      /* UART baud rate, as VER? states it (baud=) */
} lk_board;

typedef struct {
    uint8_t type;          /* LK_CTRL_TYPE: enum lk_type */
    const float *params;   /* LK_PARAMS */
    uint16_t nparams;      /* LK_PARAMS_N */
    const float *gr, *gy, *gu; /* LK_GOLDEN_R/Y/U */
    uint16_t gn;           /* LK_GOLDEN_N */
    float (*read)(const float *p); /* reads one value (pgm_read_float on the AVR); 0: *p */
} lk_defaults;

typedef struct lk_dev {
    const lk_board *board;
    const lk_defaults *defs;
    void (*kick)(void *arg);
    void *kick_arg;
    lk_tx tx;
    lk_ctrl slot[2];         /* active + staging: COMMIT swaps them between samples */
    uint16_t slot_crc[2];    /* CRC-16 of the vector each slot was built from (the echo) */
    uint16_t slot_n[2];      /* and its length */
    uint8_t slot_inside[2];  /* its own clamp lies within the board's range: no second clamp */
    volatile uint8_t active;
    uint8_t have_coef;       /* slot[active] holds a validated controller */
    uint8_t staged;          /* the other slot holds a run-time update awaiting SWAP */
    float shadow[LK_SHADOW_N];
    uint16_t shadow_len;     /* extent written by P since the last COMMIT */
    uint8_t shadow_set[(LK_SHADOW_N + 7) / 8]; /* which slots P wrote since then */
    volatile uint8_t state, mode, fault;
    float ref, uopen;        /* written by the main loop in a critical section */
    int16_t ref_mv;          /* ref in millivolts (the frame's r), set with ref */
    int16_t ref_q15;         /* ref in Q15 of q15_yfs (the fixed-point controller's r) */
    uint8_t ext_type;        /* a fixed-point controller of this type runs in the target's
                              * ISR (lk_dev_set_q15; 0: none) */
    float q15_rscale;        /* Q15 per volt of r: 32768 / the input full scale */
    uint16_t wd_ms;
    uint32_t wd_limit;       /* ticks */
    uint32_t wd_ticks;
    volatile uint8_t wd_feed;
    volatile uint16_t seq;   /* seq of the next frame (STATUS?) */
    volatile uint8_t tick;   /* control periods, counted by the timer ISR (lk_dev_tick) */
    uint8_t last_tick, first_step;
    uint16_t seq_step;       /* period index since START (mod 65536) of this step's frame */
    volatile uint16_t ovr;
    volatile uint8_t msg;    /* unsolicited lines requested by the ISR */
    uint8_t running_step;    /* state was RUN at this step: post() sends a frame */
    float r_step, y_step;
    int16_t r_step_mv, r_step_q15;
    char line[LK_LINE_MAX + 1];
    uint8_t len, toolong;    /* toolong: LK_RX_TOOLONG, LK_RX_NUL bits (lk_dev.c) */
} lk_dev;

void lk_dev_init(lk_dev *d, const lk_board *b, const lk_defaults *defs,
                 void (*kick)(void *arg), void *kick_arg);
void lk_dev_boot(lk_dev *d);           /* prints "# labkit-fw ... boot" */
void lk_dev_rx(lk_dev *d, uint8_t c);  /* main loop: one received byte */
void lk_dev_poll(lk_dev *d);           /* main loop: unsolicited lines (# FAULT ...) */
float lk_dev_step(lk_dev *d, float y); /* control ISR: u to apply, within the board range */
/* The fixed-point path (the Uno with a --fixed-point header): the target runs a Q15
 * controller of `type` (lk_q15.h) itself; the device selects it (MODE type), converts every
 * REF to Q15 of y_fs volts once (ref_q15), accepts START for it, and in the ISR
 * lk_dev_begin() does the watchdog and the numbering: 0 = do not run (output the safe
 * value), 1 = run the step with r_step_q15, 2 = the same, first step since START (reset the
 * controller's state first). The float path's lk_dev_step() is lk_dev_begin() + lk_ctrl. */
void lk_dev_set_q15(lk_dev *d, uint8_t type, float y_fs);
uint8_t lk_dev_begin(lk_dev *d);
void lk_dev_post(lk_dev *d, float u_applied); /* control ISR: frame, seq */
void lk_dev_post_mv(lk_dev *d, int16_t y_mv, int16_t u_mv); /* the same, in millivolts */
void lk_dev_tick(lk_dev *d);           /* timer ISR: one control period began */
void lk_dev_overrun(lk_dev *d);        /* timer ISR: that period's step was skipped */

/* Handle one complete command line (without its terminator); the reply goes to the TX
 * queue. Exposed for the host tests. */
void lk_dev_command(lk_dev *d, char *line);

#ifdef __cplusplus
}
#endif

#endif
