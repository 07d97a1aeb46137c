/* test_number_strtod.c - number_parse gives the same bits as strtod
 * (src/core/number.c), in bulk.
 *
 * strtod in the "C" locale is the reference (glibc's rounds correctly, ties
 * to even). Every text is copied to a heap block of exactly its length, so
 * AddressSanitizer stops any read at or past `end`, and number_parse must
 * consume all of it. Cases: every word of the shared corpus that strtod
 * reads whole; millions of random decimals of 1-25 digits with and without
 * exponents; exact midpoints between two doubles and their neighbours one
 * digit away; random doubles of every exponent printed with 1-25 digits
 * (subnormals, values next to DBL_MAX and past it included); and every
 * decimal exponent of the power-of-five table.
 */
#include "support.h"

#include <float.h>
#include <locale.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/number.h"

typedef struct {
    long checked;
    long mismatches;
    char first[160];
} tally;

/* Compare number_parse and strtod on `text` (NUL-terminated, fully a
 * number by strtod's reading). */
static void check_text(tally *t, const char *text, size_t length)
{
    char *exact = malloc(length ? length : 1);
    assert_non_null(exact);
    memcpy(exact, text, length);
    double value = -12345.0;
    const char *after = number_parse(exact, exact + length, &value);
    double reference = strtod(text, NULL);
    t->checked++;
    if (after != exact + length || memcmp(&value, &reference, sizeof value) != 0) {
        if (t->mismatches++ == 0)
            snprintf(t->first, sizeof t->first, "%.60s: %a, strtod %a (used %d of %d)", text,
                     value, reference, after ? (int)(after - exact) : -1, (int)length);
    }
    free(exact);
}

static void check_string(tally *t, const char *text)
{
    check_text(t, text, strlen(text));
}

static void assert_tally(const tally *t, const char *what)
{
    print_message("  %s: %ld texts, %ld differ\n", what, t->checked, t->mismatches);
    if (t->mismatches)
        fail_msg("%s: %ld of %ld differ from strtod, first %s", what, t->mismatches, t->checked,
                 t->first);
}

/* ---- random decimals of 1-25 digits -------------------------------------------------- */

static void random_digits_text(char *out, uint64_t *rng)
{
    int digits = 1 + (int)(support_random_u64(rng) % 25);
    int k = 0;
    if (support_random_u64(rng) % 3 == 0)
        out[k++] = '-';
    else if (support_random_u64(rng) % 16 == 0)
        out[k++] = '+';
    int point = (int)(support_random_u64(rng) % (uint64_t)(digits + 2)); /* digits + 1: none */
    int leading_zeros = support_random_u64(rng) % 4 == 0 ? (int)(support_random_u64(rng) % 8) : 0;
    for (int d = 0; d < digits; d++) {
        if (d == point)
            out[k++] = '.';
        out[k++] = d < leading_zeros ? '0' : (char)('0' + support_random_u64(rng) % 10);
    }
    if (point == digits && support_random_u64(rng) % 2)
        out[k++] = '.'; /* "12." */
    switch (support_random_u64(rng) % 4) {
    case 0: /* any exponent the table covers, and a little beyond */
        k += sprintf(out + k, "e%d", (int)(support_random_u64(rng) % 720) - 360);
        break;
    case 1: /* exponents as exporters print them */
        k += sprintf(out + k, "E%+03d", (int)(support_random_u64(rng) % 61) - 30);
        break;
    default:
        break;
    }
    out[k] = '\0';
}

static void test_random_decimals_match_strtod(void **state)
{
    (void)state;
    uint64_t rng = 0x9E3779B97F4A7C15u;
    tally t = {0};
    char text[96];
    for (long i = 0; i < 2000000; i++) {
        random_digits_text(text, &rng);
        check_string(&t, text);
    }
    assert_tally(&t, "random 1-25 digit decimals");
}

/* ---- midpoints between two doubles ---------------------------------------------------- */

/* Decimal text of the 128-bit unsigned `v`, with a point `point` digits from
 * the right (0: none). */
__extension__ typedef unsigned __int128 u128;
static int format_u128(char *out, u128 v, int point)
{
    char digits[64];
    int n = 0;
    do {
        digits[n++] = (char)('0' + (int)(v % 10));
        v /= 10;
    } while (v);
    while (n <= point)
        digits[n++] = '0';
    int k = 0;
    for (int i = n - 1; i >= 0; i--) {
        out[k++] = digits[i];
        if (i == point && point > 0)
            out[k++] = '.';
    }
    out[k] = '\0';
    return k;
}

static void test_midpoints_match_strtod(void **state)
{
    (void)state;
    uint64_t rng = 0x243F6A8885A308D3u;
    tally t = {0};
    char text[96];
    for (long i = 0; i < 300000; i++) {
        /* (2m + 1) * 2^s lies halfway between m * 2^(s+1) and (m + 1) * 2^(s+1) */
        uint64_t m = (UINT64_C(1) << 52) | (support_random_u64(&rng) & ((UINT64_C(1) << 52) - 1));
        u128 odd = (u128)m * 2 + 1;
        int s = (int)(support_random_u64(&rng) % 40) - 12; /* 2^-12 .. 2^27 */
        u128 v;
        int point = 0;
        if (s >= 0) {
            v = odd << s;
        } else {
            v = odd; /* odd / 2^k = odd * 5^k / 10^k */
            for (int k = 0; k < -s; k++)
                v *= 5;
            point = -s;
        }
        for (int delta = -1; delta <= 1; delta++) {
            format_u128(text, v + (u128)(int64_t)delta, point);
            check_string(&t, text);
        }
        /* and the same digits with an explicit exponent */
        int n = format_u128(text, v, 0);
        snprintf(text + n, sizeof text - (size_t)n, "e-%d", point);
        check_string(&t, text);
    }
    /* known ties and near-ties */
    const char *fixed[] = {
        "9007199254740993", "9007199254740995", "9007199254740993.0000000001",
        "9007199254740992.9999999999", "1.00000000000000011102230246251565404236316680908203125",
        "1.00000000000000011102230246251565404236316680908203124",
        "1.00000000000000011102230246251565404236316680908203126",
        "0.500000000000000027755575615628913510590791702270507812",
        "2.2250738585072011e-308", "2.2250738585072012e-308", "2.2250738585072014e-308",
        "4.9406564584124654e-324", "2.4703282292062327e-324", "2.4703282292062328e-324",
        "1.7976931348623157e308", "1.7976931348623158e308", "1.7976931348623159e308",
        "1.797693134862315807e308", "1.797693134862315808e308", "1e-324", "1e-400", "1e309",
        "0.1", "0.2", "0.3", "123456789012345678901234", "1234567890123456789e-340",
    };
    for (size_t i = 0; i < sizeof fixed / sizeof *fixed; i++)
        check_string(&t, fixed[i]);
    assert_tally(&t, "midpoints and their neighbours");
}

/* ---- random doubles of every exponent, 1-25 digits ------------------------------------ */

static void test_printed_doubles_match_strtod(void **state)
{
    (void)state;
    uint64_t rng = 0x13198A2E03707344u;
    tally t = {0};
    char text[96];
    for (long i = 0; i < 400000; i++) {
        uint64_t bits = support_random_u64(&rng);
        if (i % 4 == 0)
            bits &= UINT64_C(0x800FFFFFFFFFFFFF); /* subnormal */
        else if (i % 4 == 1)
            bits |= UINT64_C(0x7FE0000000000000); /* near DBL_MAX */
        double v;
        memcpy(&v, &bits, sizeof v);
        if (!isfinite(v))
            continue;
        int precision = 1 + (int)(support_random_u64(&rng) % 25);
        snprintf(text, sizeof text, "%.*e", precision - 1, v);
        check_string(&t, text);
        /* mocap sized values, printed as exporters do */
        snprintf(text, sizeof text, "%.*f", (int)(support_random_u64(&rng) % 10),
                 support_random_range(&rng, -400.0, 400.0));
        check_string(&t, text);
    }
    assert_tally(&t, "printed doubles");
}

/* Every decimal exponent: exact powers of ten, and 19-digit significands
 * at both ends (one table row each). */
static void test_every_exponent_matches_strtod(void **state)
{
    (void)state;
    tally t = {0};
    char text[96];
    uint64_t rng = 0xA4093822299F31D0u;
    for (int q = -360; q <= 320; q++) {
        snprintf(text, sizeof text, "1e%d", q);
        check_string(&t, text);
        snprintf(text, sizeof text, "9999999999999999999e%d", q);
        check_string(&t, text);
        snprintf(text, sizeof text, "1000000000000000001e%d", q);
        check_string(&t, text);
        for (int r = 0; r < 20; r++) {
            snprintf(text, sizeof text, "%llue%d",
                     (unsigned long long)(support_random_u64(&rng) % UINT64_C(10000000000000000000)),
                     q);
            check_string(&t, text);
        }
    }
    assert_tally(&t, "every exponent");
}

/* ---- the shared corpus ------------------------------------------------------------------- */

static void test_corpus_numbers_match_strtod(void **state)
{
    (void)state;
    const char *dir = support_shared_dir();
    if (dir == NULL)
        skip();
    char **names;
    int count = support_list_bvh(dir, &names);
    assert_true(count > 0);
    tally t = {0};
    for (int i = 0; i < count; i++) {
        char *path = support_path_join(dir, names[i]);
        size_t length;
        char *text = support_read_file(path, &length);
        assert_non_null(text);
        char *p = text, *end = text + length;
        while (p < end) {
            while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r'))
                p++;
            char *word = p;
            while (p < end && !(*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r'))
                p++;
            if (p == word)
                continue;
            char saved = *p; /* text is NUL-terminated at `end` */
            *p = '\0';
            char *stop;
            strtod(word, &stop);
            bool is_number = stop == p && (word[0] == '-' || word[0] == '+' || word[0] == '.' ||
                                           (word[0] >= '0' && word[0] <= '9'));
            if (is_number)
                check_text(&t, word, (size_t)(p - word));
            *p = saved;
        }
        free(text);
        free(path);
    }
    support_free_names(names, count);
    assert_tally(&t, "corpus numbers");
    assert_true(t.checked > 1000000);
}

int main(void)
{
    setlocale(LC_ALL, "C");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_random_decimals_match_strtod),
        cmocka_unit_test(test_midpoints_match_strtod),
        cmocka_unit_test(test_printed_doubles_match_strtod),
        cmocka_unit_test(test_every_exponent_matches_strtod),
        cmocka_unit_test(test_corpus_numbers_match_strtod),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
