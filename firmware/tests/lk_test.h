/* Minimal test counters for the firmware host tests: every CHECK counts as one test;
 * lk_test_summary() prints the line CI reads: "N passed, M failed". */
#ifndef LK_TEST_H
#define LK_TEST_H

#include <stdio.h>
#include <string.h>

extern int lk_test_pass, lk_test_fail;

#define CHECK(cond, ...)                                                        \
    do {                                                                        \
        if (cond) {                                                             \
            lk_test_pass++;                                                     \
        } else {                                                                \
            lk_test_fail++;                                                     \
            printf("FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);              \
            printf(__VA_ARGS__);                                                \
            printf("\n");                                                       \
        }                                                                       \
    } while (0)

#define CHECK_F(a, b) CHECK((a) == (b), "%.9g != %.9g", (double)(a), (double)(b))
#define CHECK_STR(a, b)                                                         \
    do {                                                                        \
        const char *lk_a_ = (a), *lk_b_ = (b);                                  \
        CHECK(strcmp(lk_a_, lk_b_) == 0, "got [%s], want [%s]", lk_a_, lk_b_);  \
    } while (0)

#endif
