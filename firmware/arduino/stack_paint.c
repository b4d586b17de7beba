/* Stack painting for the stack-margin report (bare build and simavr harness): before the C
 * runtime starts, fill the RAM between the end of .bss and the stack top with 0xC5. After a
 * run, the harness counts the bytes still painted above _end: that is the stack margin. */
#include <stdint.h>

extern uint8_t _end;
extern uint8_t __stack;

void lk_paint_stack(void) __attribute__((naked, used, section(".init1")));

void lk_paint_stack(void)
{
    __asm__ __volatile__(
        "    ldi r30, lo8(_end)\n"
        "    ldi r31, hi8(_end)\n"
        "    ldi r24, 0xC5\n"
        "    ldi r25, hi8(__stack)\n"
        "1:  st Z+, r24\n"
        "    cpi r30, lo8(__stack)\n"
        "    cpc r31, r25\n"
        "    brlo 1b\n"
        "    breq 1b\n" ::);
}
