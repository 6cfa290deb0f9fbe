/* Minimal C test harness: CHECK macros and a closing "N passed, M failed" line. */
#ifndef CHECK_H
#define CHECK_H

#include <math.h>
#include <stdio.h>

static int check_passed, check_failed;

#define CHECK(cond)                                                          \
  do {                                                                       \
    if (cond) {                                                              \
      check_passed++;                                                        \
    } else {                                                                 \
      check_failed++;                                                        \
      printf("%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);        \
    }                                                                        \
  } while (0)

#define CHECK_NEAR(a, b, tol)                                                             \
  do {                                                                                    \
    double a_ = (double)(a), b_ = (double)(b);                                            \
    if (fabs(a_ - b_) <= (tol)) {                                                         \
      check_passed++;                                                                     \
    } else {                                                                              \
      check_failed++;                                                                     \
      printf("%s:%d: CHECK_NEAR failed: %s = %g, %s = %g\n", __FILE__, __LINE__, #a, a_, #b, \
             b_);                                                                         \
    }                                                                                     \
  } while (0)

static int check_report(const char *suite) {
  printf("%s: %d passed, %d failed\n", suite, check_passed, check_failed);
  return check_failed ? 1 : 0;
}

#endif
