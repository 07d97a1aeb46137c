/* test_dtoa.c - the number formatter (src/api/dtoa.{h,c}) against printf.
 *
 * dtoa_g must write exactly what glibc's printf("%.*g") writes, for every
 * precision 1..17: on random bit patterns (every exponent, subnormals
 * included), random decimal strings read by strtod (the numbers clips and
 * clients really hold), powers of ten and their neighbours, exact
 * rounding ties, and the edges (zeros, the smallest subnormal, the largest
 * double). dtoa_json must write what jansson writes for json_real. The
 * default run compares a few million values (seconds under ASan); set
 * BVHD_DTOA_SCALE (a multiplier, `make dtoa-long` uses 50) for a longer run.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <float.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/dtoa.h"

static uint64_t rng_state = 0x9e3779b97f4a7c15ULL;

static uint64_t next_random(void)
{
    /* xorshift64* */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 0x2545f4914f6cdd1dULL;
}

static long scale(void)
{
    const char *text = getenv("BVHD_DTOA_SCALE");
    long value = text ? strtol(text, NULL, 10) : 1;
    return value > 0 ? value : 1;
}

static double from_bits(uint64_t bits)
{
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

static unsigned long compared;

/* dtoa_g(x, p) == printf("%.*g", p, x), with a message naming the case. */
static void check(double x, int precision)
{
    char mine[DTOA_BUFFER_SIZE], theirs[DTOA_BUFFER_SIZE];
    size_t length = dtoa_g(x, precision, mine);
    snprintf(theirs, sizeof theirs, "%.*g", precision, x);
    compared++;
    if (strcmp(mine, theirs) != 0 || length != strlen(theirs)) {
        print_error("%%.%dg of %a: dtoa '%s', printf '%s'\n", precision, x, mine, theirs);
        fail();
    }
}

static void check_every_precision(double x)
{
    for (int p = 1; p <= 17; p++) {
        check(x, p);
        check(-x, p);
    }
}

static void test_edges(void **state)
{
    (void)state;
    const double edges[] = {
        0.0, 5e-324, 1e-323, 2.2250738585072009e-308, 2.2250738585072014e-308,
        DBL_MAX, DBL_MIN, DBL_EPSILON, 1.0, 0.1, 0.2, 0.3, 1.0 / 3.0, 2.0 / 3.0,
        9.5, 99.5, 999.5, 0.95, 0.0095, 9.9999999999999995, 0.5, 1.5, 2.5, 3.5,
        0.125, 0.375, 125.0, 1250.0, 0.0001, 0.00001, 123456.0, 1234567.0,
        9007199254740993.0, 9007199254740992.0, 18446744073709551616.0,
        1e15, 1e16, 1e17, 1e21, 1e22, 1e23, 4.35, 1.005, 2.675, 0.045,
    };
    for (size_t i = 0; i < sizeof edges / sizeof edges[0]; i++)
        check_every_precision(edges[i]);
    /* negative zero keeps its sign, as printf's "-0" */
    char text[DTOA_BUFFER_SIZE];
    assert_int_equal(dtoa_g(-0.0, 6, text), 2);
    assert_string_equal(text, "-0");
    /* NaN and infinities print as printf prints them */
    check(INFINITY, 5);
    check(-INFINITY, 17);
    check(NAN, 3);
    /* precision outside 1..17 still works (< 1 is 1; 18..31 via printf) */
    dtoa_g(0.1, 0, text);
    assert_string_equal(text, "0.1");
    for (int p = 18; p <= 31; p++)
        check(0.1, p);
}

static void test_powers_of_ten(void **state)
{
    (void)state;
    for (int e = -323; e <= 308; e++) {
        char text[32];
        snprintf(text, sizeof text, "1e%d", e);
        double x = strtod(text, NULL);
        check_every_precision(x);
        check_every_precision(nextafter(x, 0.0));
        check_every_precision(nextafter(x, INFINITY));
    }
    for (int e = -1074; e <= 1023; e++) /* and of two */
        check_every_precision(ldexp(1.0, e));
}

static void test_random_bits(void **state)
{
    (void)state;
    long count = 1500000 * scale();
    unsigned long slow_before = dtoa_slow_calls();
    long finite = 0;
    for (long i = 0; i < count; i++) {
        uint64_t bits = next_random();
        if (i % 16 == 0)
            bits &= 0x800fffffffffffffULL; /* subnormals */
        double x = from_bits(bits);
        if (!isfinite(x))
            continue;
        finite++;
        check(x, 1 + (int)(next_random() % 17));
    }
    /* the fast path decides nearly everything */
    unsigned long slow = dtoa_slow_calls() - slow_before;
    assert_true(slow * 10000 < (unsigned long)finite);
}

static void test_random_decimals(void **state)
{
    (void)state;
    long count = 1000000 * scale();
    for (long i = 0; i < count; i++) {
        /* 1..17 random digits, a random exponent, read as the nearest double */
        int digits = 1 + (int)(next_random() % 17);
        char text[48];
        int at = 0;
        for (int d = 0; d < digits; d++)
            text[at++] = (char)('0' + next_random() % 10);
        int exponent = (int)(next_random() % 40) - 20;
        if (i % 8 == 0)
            exponent = (int)(next_random() % 640) - 330;
        snprintf(text + at, sizeof text - (size_t)at, "e%d", exponent);
        double x = strtod(text, NULL);
        if (!isfinite(x))
            continue;
        /* at its own digit count (the round trip) and at a random one */
        check(x, digits);
        check(x, 1 + (int)(next_random() % 17));
    }
}

static void test_ties(void **state)
{
    (void)state;
    long count = 200000 * scale();
    for (long i = 0; i < count; i++) {
        /* n = an integer ending in 5 below 2^53: at one digit fewer than it
         * has, %.*g must round the exact tie to even */
        uint64_t n = (next_random() % (1ULL << 53) / 10) * 10 + 5;
        int digits = 0;
        for (uint64_t v = n; v; v /= 10)
            digits++;
        double x = (double)n;
        if (digits >= 2)
            check(x, digits - 1);
        /* and the same digits scaled by a power of two (exact ties of
         * binary fractions: m / 2^k has k decimals) */
        int k = (int)(next_random() % 20);
        double y = ldexp((double)(n % (1ULL << 30)), -k);
        for (int p = 1; p <= 17; p++)
            check(y, p);
    }
}

/* jansson's json_dumps of json_real(x) at a precision */
static void check_json(double x, int precision)
{
    json_t *real = json_real(x);
    char *theirs = json_dumps(real, JSON_ENCODE_ANY | JSON_REAL_PRECISION(precision));
    char mine[DTOA_BUFFER_SIZE];
    size_t length = dtoa_json(x, precision, mine);
    if (theirs == NULL || strcmp(mine, theirs) != 0 || length != strlen(theirs)) {
        print_error("JSON precision %d of %a: dtoa '%s', jansson '%s'\n", precision, x, mine,
                    theirs ? theirs : "(null)");
        fail();
    }
    free(theirs);
    json_decref(real);
}

static void test_json_spelling(void **state)
{
    (void)state;
    const double values[] = {0.0, -0.0, 1.0, 100.0, 1e20, 1e-5, -2.5e-300, 123456789.0,
                             0.1, 5e-324, DBL_MAX, 1e16, 1e17, 12345678901234567890.0};
    for (size_t i = 0; i < sizeof values / sizeof values[0]; i++)
        for (int p = 0; p <= 31; p++)
            check_json(values[i], p);
    long count = 200000 * scale();
    for (long i = 0; i < count; i++) {
        double x = from_bits(next_random());
        if (isfinite(x))
            check_json(x, (int)(next_random() % 18));
    }
    char text[DTOA_BUFFER_SIZE];
    assert_int_equal(dtoa_json(NAN, 7, text), 4); /* JSON has no NaN */
    assert_string_equal(text, "null");
    dtoa_json(-INFINITY, 7, text);
    assert_string_equal(text, "null");
    dtoa_json(-0.0, 7, text);
    assert_string_equal(text, "-0.0");
    dtoa_json(1e20, 7, text);
    assert_string_equal(text, "1e20");
}

/* Precision 12 (POST /ik's, a specialised copy of the formatter) against
 * jansson: random bit patterns, values of a pose's ranges, and exact ties
 * of 13 digits (ending in 5: to even). */
static void test_json_precision_12(void **state)
{
    (void)state;
    const double values[] = {0.0, -0.0, 1.0, 100.0, 1e20, 1e-5, -2.5e-300, 123456789.0, 0.1,
                             5e-324, DBL_MAX, 1e12, 1e11, 999999999999.5, 0.00012345678901234,
                             92.8, -8.97807645234, 1.2809491336e-14};
    for (size_t i = 0; i < sizeof values / sizeof values[0]; i++) {
        const double near[3] = {values[i], nextafter(values[i], INFINITY),
                                nextafter(values[i], -INFINITY)};
        for (int k = 0; k < 3; k++)
            if (isfinite(near[k])) /* jansson refuses infinities */
                check_json(near[k], 12);
    }
    long count = 100000 * scale();
    for (long i = 0; i < count; i++) {
        double x = from_bits(next_random());
        if (isfinite(x))
            check_json(x, 12);
        double unit = (double)(next_random() >> 11) / 9007199254740992.0; /* [0, 1) */
        check_json(2 * unit - 1, 12);           /* a quaternion's component */
        check_json((unit - 0.5) * 400, 12);     /* a position or an angle */
        /* 13 digits ending in 5, exact, times a power of ten: a true tie */
        uint64_t tie = (next_random() % 900000000000ULL + 100000000000ULL) * 10 + 5;
        check_json((double)tie, 12);
        check_json((double)tie / 1e3, 12);      /* near-ties (1e3 is inexact for them) */
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_edges),
        cmocka_unit_test(test_powers_of_ten),
        cmocka_unit_test(test_random_bits),
        cmocka_unit_test(test_random_decimals),
        cmocka_unit_test(test_ties),
        cmocka_unit_test(test_json_spelling),
        cmocka_unit_test(test_json_precision_12),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    printf("dtoa: %lu values compared with printf (BVHD_DTOA_SCALE=%ld)\n", compared, scale());
    return failed;
}
