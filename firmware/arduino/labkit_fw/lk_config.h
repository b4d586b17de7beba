/* labkit firmware core: compile-time limits (firmware/PROTOCOL.md, section 3). */
#ifndef LK_CONFIG_H
#define LK_CONFIG_H

#include <stdint.h>

#if defined(__TMS320C28XX__) && !defined(UINT8_MAX)
/* C28x has no 8-bit type (CHAR_BIT = 16): the core masks every 8-bit quantity it wraps
 * (CRC, seq, ring indices), so the least-width types serve. */
typedef uint_least8_t uint8_t;
#endif

#define LK_FW_VERSION "2.0.0"
#define LK_PROTO_VERSION 2

#define LK_MAX_SOS 4   /* second-order sections */
#define LK_MAX_RST 8   /* max degree of R, S, T */
#define LK_MAX_SS 4    /* observer states */
#define LK_SHADOW_N 64 /* floats in the shadow parameter buffer */
#define LK_LINE_MAX 96 /* command line length including the terminating '\n' */

#define LK_WD_MIN_MS 50u
#define LK_WD_MAX_MS 60000u
#define LK_WD_DEFAULT_MS 1000u

/* TX queues (sizes must be powers of two <= 256: indices are uint8_t) */
#define LK_TXQ_FRAME 128u
#define LK_TXQ_LINE 128u
/* the reply being composed (one static buffer): the longest reply, STATUS? with every field
 * at its widest, is 101 bytes with "*HH\n" (16 bytes less than a ring-sized buffer: stack) */
#define LK_REPLY_MAX 112u

/* String literals of the replies live in flash on the AVR (its RAM is 2 KB). */
#if defined(__AVR__)
#include <avr/pgmspace.h>
#define LK_FLASH_STR(s) PSTR(s)
#define LK_RD8(p) pgm_read_byte(p)
#define LK_STREQ(a, lit) (strcmp_P((a), PSTR(lit)) == 0)
#define LK_FLASH_TABLE PROGMEM /* constant tables read with LK_RD8 */
#else
#define LK_FLASH_TABLE
#define LK_FLASH_STR(s) (s)
#define LK_RD8(p) (*(const unsigned char *)(p))
#define LK_STREQ(a, lit) (strcmp((a), (lit)) == 0)
#endif

/* Keep a function out of line: its locals then live on the stack only while it runs, not in
 * the frame of every caller (the AVR's stack is what is left of 2 KB of RAM). */
#if defined(__GNUC__)
#define LK_NOINLINE __attribute__((noinline))
#else
#define LK_NOINLINE
#endif

/* Critical sections around multi-byte data shared between the main loop and the control ISR. */
#if defined(__AVR__)
#include <avr/io.h>
#define LK_CRIT_BEGIN() uint8_t lk_sreg_ = SREG; __asm__ __volatile__("cli" ::: "memory")
#define LK_CRIT_END() SREG = lk_sreg_
#elif defined(__TMS320C28XX__)
#define LK_CRIT_BEGIN() unsigned int lk_st_ = __disable_interrupts()
#define LK_CRIT_END() __restore_interrupts(lk_st_)
#else
#define LK_CRIT_BEGIN() do { } while (0)
#define LK_CRIT_END() do { } while (0)
#endif

#endif
