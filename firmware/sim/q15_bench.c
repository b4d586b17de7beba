/* q15_bench: cycles of one controller step on the ATmega328P, in simavr.
 *
 *   q15_bench ELF [--syms FILE] [--profile NAME]
 *
 * Runs an ELF built from firmware/sim/q15_bench_avr.c: a write of id != 0 to GPIOR0 opens a
 * segment, a write of 0 closes it (no interrupts run: the count is the step's own cycles);
 * bytes written to GPIOR1 are text lines ("NAME id name" names a segment, the others are
 * printed).  Prints "SEG name count max mean min" per segment.  --profile NAME with --syms
 * (the output of avr-nm -n) splits the cycles of that segment per function: "PROF sym cycles".
 * labkit.fixedpoint.avr_bench builds and runs it.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_io.h"

#define GPIOR0_ADDR 0x3E
#define GPIOR1_ADDR 0x4A
#define NSEG 64
#define FLASH_WORDS (32768 / 2)
#define MAX_CYCLES 400000000ull

static avr_t *avr;
static struct {
    char name[32];
    uint64_t max, min, sum;
    long count;
} seg[NSEG];
static int cur, prof_id = -1;
static uint64_t t0;
static char line[256], prof_name[32];
static int nl;
static uint64_t hist[FLASH_WORDS];

static void on_gpior0(struct avr_t *a, avr_io_addr_t addr, uint8_t v, void *p)
{
    (void)p;
    a->data[addr] = v;
    if (v) {
        cur = v < NSEG ? v : 0;
        t0 = a->cycle;
    } else if (cur) {
        uint64_t d = a->cycle - t0;
        if (!seg[cur].count || d < seg[cur].min)
            seg[cur].min = d;
        if (d > seg[cur].max)
            seg[cur].max = d;
        seg[cur].sum += d;
        seg[cur].count++;
        cur = 0;
    }
}

static void on_gpior1(struct avr_t *a, avr_io_addr_t addr, uint8_t v, void *p)
{
    (void)p;
    a->data[addr] = v;
    if (v != '\n') {
        if (nl < (int)sizeof line - 1)
            line[nl++] = (char)v;
        return;
    }
    line[nl] = 0;
    nl = 0;
    if (!strncmp(line, "NAME ", 5)) {
        int id = atoi(line + 5);
        const char *nm = strchr(line + 5, ' ');
        if (id > 0 && id < NSEG && nm) {
            snprintf(seg[id].name, sizeof seg[id].name, "%s", nm + 1);
            if (!strcmp(seg[id].name, prof_name))
                prof_id = id;
        }
    } else {
        printf("%s\n", line);
    }
}

static void profile_out(const char *syms)
{
    FILE *f = fopen(syms, "r");
    char nm[128], ty;
    unsigned long addr, prev = 0;
    char prev_nm[128] = "(start)";
    if (!f) {
        fprintf(stderr, "q15_bench: cannot open %s\n", syms);
        return;
    }
    while (fscanf(f, "%lx %c %127s", &addr, &ty, nm) == 3) {
        uint64_t s = 0;
        unsigned long w;
        if (ty != 'T' && ty != 't')
            continue;
        for (w = prev / 2; w < addr / 2 && w < FLASH_WORDS; w++)
            s += hist[w];
        if (s)
            printf("PROF %s %llu\n", prev_nm, (unsigned long long)s);
        prev = addr;
        snprintf(prev_nm, sizeof prev_nm, "%s", nm);
    }
    {
        uint64_t s = 0;
        unsigned long w;
        for (w = prev / 2; w < FLASH_WORDS; w++)
            s += hist[w];
        if (s)
            printf("PROF %s %llu\n", prev_nm, (unsigned long long)s);
    }
    fclose(f);
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    const char *syms = NULL;
    int i, st = cpu_Running;
    if (argc < 2) {
        fprintf(stderr, "usage: q15_bench ELF [--syms FILE] [--profile NAME]\n");
        return 2;
    }
    for (i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "--syms") && i + 1 < argc)
            syms = argv[++i];
        else if (!strcmp(argv[i], "--profile") && i + 1 < argc)
            snprintf(prof_name, sizeof prof_name, "%s", argv[++i]);
        else {
            fprintf(stderr, "q15_bench: unknown option %s\n", argv[i]);
            return 2;
        }
    }
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "q15_bench: cannot read ELF %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) {
        fprintf(stderr, "q15_bench: simavr does not know atmega328p\n");
        return 2;
    }
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    avr->frequency = 16000000;
    avr->log = 0;
    avr_register_io_write(avr, GPIOR0_ADDR, on_gpior0, NULL);
    avr_register_io_write(avr, GPIOR1_ADDR, on_gpior1, NULL);
    while (avr->cycle < MAX_CYCLES) {
        uint32_t pc = avr->pc;
        uint64_t c0 = avr->cycle;
        st = avr_run(avr);
        if (cur && cur == prof_id && pc / 2 < FLASH_WORDS)
            hist[pc / 2] += avr->cycle - c0;
        if (st == cpu_Done || st == cpu_Crashed)
            break;
    }
    for (i = 1; i < NSEG; i++)
        if (seg[i].count)
            printf("SEG %s %ld %llu %.1f %llu\n", seg[i].name[0] ? seg[i].name : "?",
                   seg[i].count, (unsigned long long)seg[i].max,
                   (double)seg[i].sum / seg[i].count, (unsigned long long)seg[i].min);
    if (prof_id > 0 && syms)
        profile_out(syms);
    if (prof_id > 0 && getenv("Q15_BENCH_PCS")) /* debugging aid: the hottest addresses */
        for (i = 0; i < FLASH_WORDS; i++)
            if (hist[i] > (uint64_t)atol(getenv("Q15_BENCH_PCS")))
                printf("PC %05x %llu\n", 2 * i, (unsigned long long)hist[i]);
    if (st == cpu_Crashed) {
        fprintf(stderr, "q15_bench: the MCU crashed at pc 0x%x\n", (unsigned)avr->pc);
        return 1;
    }
    return st == cpu_Done ? 0 : 1;
}
