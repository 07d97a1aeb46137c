/* test_number_short.c - number_parse_short, the inline short-number path
 * of the MOTION loop (src/core/number.h).
 *
 * It must give number_parse's bits and end pointer whenever it answers,
 * answer for every short form when the buffer leaves room for its 8-byte
 * loads, and never read past `end`: every text here sits in a heap block
 * of exactly its length, so AddressSanitizer catches a byte read beyond.
 */
#include "support.h"

#include <locale.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/number.h"

static int same_bits(double a, double b)
{
    return memcmp(&a, &b, sizeof a) == 0;
}

/* Run number_parse_short on exactly `length` bytes of `text` (copied into
 * a block of that size) and check it against number_parse and strtod.
 * Returns 1 when it answered, 0 when it passed the number on. */
static int check_one(const char *text, size_t length)
{
    char *exact = malloc(length ? length : 1);
    assert_non_null(exact);
    memcpy(exact, text, length);
    double value = -777.0, reference = -777.0;
    const char *after = number_parse_short(exact, exact + length, &value);
    int answered = after != NULL;
    if (answered) {
        const char *general = number_parse(exact, exact + length, &reference);
        if (general != after)
            fail_msg("\"%.*s\": short path stops at %d, number_parse at %d", (int)length, text,
                     (int)(after - exact), general ? (int)(general - exact) : -1);
        if (!same_bits(value, reference))
            fail_msg("\"%.*s\": short path %a, number_parse %a", (int)length, text, value,
                     reference);
        char copy[64];
        memcpy(copy, text, (size_t)(after - exact));
        copy[after - exact] = '\0';
        if (!same_bits(value, strtod(copy, NULL)))
            fail_msg("\"%s\": short path %a, strtod %a", copy, value, strtod(copy, NULL));
        unsigned char stop = (unsigned char)*after;
        if (!(stop == ' ' || (stop >= '\t' && stop <= '\r')))
            fail_msg("\"%.*s\": short path stops before a non-space", (int)length, text);
    }
    free(exact);
    return answered;
}

/* Every shape: sign, 0-9 integer digits, an optional '.' and 0-9 fraction
 * digits, an optional exponent, one of several next bytes (or none) and
 * 0-10 bytes after it. The short forms must be answered when 17 bytes or
 * more remain (room for both loads); everything must agree when answered. */
static void test_short_every_shape(void **state)
{
    (void)state;
    const char *signs[] = {"", "-", "+"};
    const char *exponents[] = {"", "e5", "E-3"};
    const char nexts[] = {' ', '\t', '\n', '\r', '\v', '\f', 'x', ',', '-', 'e', '\0'};
    unsigned seed = 12345;
    long answered = 0, required = 0;
    for (int s = 0; s < 3; s++)
        for (int integer = 0; integer <= 9; integer++)
            for (int point = 0; point < 2; point++)
                for (int fraction = 0; fraction <= (point ? 9 : 0); fraction++)
                    for (int e = 0; e < 3; e++)
                        for (int n = 0; n <= (int)sizeof nexts; n++)
                            for (int pad = 0; pad <= 10; pad++) {
                                char text[64];
                                int k = snprintf(text, sizeof text, "%s", signs[s]);
                                for (int i = 0; i < integer; i++) {
                                    seed = seed * 1103515245u + 12345u;
                                    text[k++] = (char)('0' + (pad == 3 ? 9 : pad == 4 ? 0
                                                               : (seed >> 16) % 10));
                                }
                                if (point)
                                    text[k++] = '.';
                                for (int i = 0; i < fraction; i++) {
                                    seed = seed * 1103515245u + 12345u;
                                    text[k++] = (char)('0' + (pad == 3 ? 9 : pad == 4 ? 0
                                                               : (seed >> 16) % 10));
                                }
                                k += snprintf(text + k, sizeof text - (size_t)k, "%s",
                                              exponents[e]);
                                int has_next = n < (int)sizeof nexts;
                                if (has_next)
                                    text[k++] = nexts[n];
                                for (int i = 0; i < pad; i++)
                                    text[k++] = (char)(i % 2 ? '7' : ' ');
                                int got = check_one(text, (size_t)k);
                                answered += got;
                                unsigned char next = has_next ? (unsigned char)nexts[n] : pad ? ' ' : 'x';
                                int short_form = s < 2 && integer <= 7 && fraction <= 7 &&
                                                 (s == 1) + integer + point + fraction <= 15 &&
                                                 integer + fraction > 0 && e == 0 &&
                                                 (next == ' ' || (next >= '\t' && next <= '\r'));
                                if (short_form && k >= 17) {
                                    required++;
                                    if (!got)
                                        fail_msg("\"%.*s\" (%d bytes): a short form passed on",
                                                 k, text, k);
                                }
                                if (got && !short_form)
                                    fail_msg("\"%.*s\": answered a form it should pass on", k,
                                             text);
                            }
    print_message("  short path: %ld answered, %ld of them required\n", answered, required);
    assert_true(required > 1000);
}

/* Random MOTION-like values (1-7 integer digits, 0-7 decimals, either
 * sign, at most 15 bytes) against strtod, a million of them. */
static void test_short_random_values(void **state)
{
    (void)state;
    unsigned long long seed = 0x9E3779B97F4A7C15ull;
    char text[64];
    for (int i = 0; i < 1000000; i++) {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        int integer = 1 + (int)(seed % 7), decimals = (int)((seed >> 8) % 8);
        int k = 0;
        if ((seed >> 16) & 1)
            text[k++] = '-';
        if (k + integer + 1 + decimals > 15)
            decimals = 15 - 1 - k - integer; /* the short form's 15 bytes */
        unsigned long long digits = seed >> 20;
        for (int d = 0; d < integer; d++, digits /= 10)
            text[k++] = (char)('0' + digits % 10);
        if (decimals) {
            text[k++] = '.';
            for (int d = 0; d < decimals; d++, digits /= 10)
                text[k++] = (char)('0' + digits % 10);
        }
        memcpy(text + k, " 0.000000 0.000000", 18);
        if (!check_one(text, (size_t)k + 18))
            fail_msg("\"%.*s\": passed on", k, text);
    }
}

int main(void)
{
    setlocale(LC_ALL, "C");
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_short_every_shape),
        cmocka_unit_test(test_short_random_values),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
