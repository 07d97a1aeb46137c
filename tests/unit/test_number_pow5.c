/* test_number_pow5.c - the 128-bit powers of five of number_parse
 * (src/core/number_pow5.h), recomputed with exact big integers.
 *
 * Row q holds T(q) in [2^127, 2^128): floor(5^q * 2^(127 - b)) for q >= 0,
 * ceil(2^(127 - b) / 5^-q) for q < 0, where b = floor(q * log2 5), which
 * number.c computes as floor(q * 152170 / 65536).
 */
#include "support.h"

#include <stdint.h>
#include <string.h>

#include "core/number_pow5.h"

enum { LIMBS = 40 }; /* 1280 bits: 2^(127 + 795) fits */

/* Little-endian base-2^32 natural numbers of LIMBS limbs. */
typedef struct {
    uint32_t limb[LIMBS];
} big;

static void big_set(big *a, uint32_t v)
{
    memset(a, 0, sizeof *a);
    a->limb[0] = v;
}

static void big_mul_small(big *a, uint32_t factor)
{
    uint64_t carry = 0;
    for (int i = 0; i < LIMBS; i++) {
        uint64_t v = (uint64_t)a->limb[i] * factor + carry;
        a->limb[i] = (uint32_t)v;
        carry = v >> 32;
    }
    assert_true(carry == 0);
}

static int big_bit_length(const big *a)
{
    for (int i = LIMBS - 1; i >= 0; i--)
        if (a->limb[i])
            for (int bit = 31; bit >= 0; bit--)
                if (a->limb[i] >> bit & 1)
                    return i * 32 + bit + 1;
    return 0;
}

static int big_bit(const big *a, int bit)
{
    return bit < 0 ? 0 : (int)(a->limb[bit / 32] >> (bit % 32) & 1);
}

static void big_shift_left_1(big *a, int low_bit)
{
    for (int i = LIMBS - 1; i > 0; i--)
        a->limb[i] = a->limb[i] << 1 | a->limb[i - 1] >> 31;
    a->limb[0] = a->limb[0] << 1 | (uint32_t)low_bit;
}

static int big_compare(const big *a, const big *b)
{
    for (int i = LIMBS - 1; i >= 0; i--)
        if (a->limb[i] != b->limb[i])
            return a->limb[i] < b->limb[i] ? -1 : 1;
    return 0;
}

static void big_subtract(big *a, const big *b)
{
    int64_t borrow = 0;
    for (int i = 0; i < LIMBS; i++) {
        int64_t v = (int64_t)a->limb[i] - b->limb[i] - borrow;
        borrow = v < 0;
        a->limb[i] = (uint32_t)(v + (borrow ? (INT64_C(1) << 32) : 0));
    }
}

static int floor_div_65536(int x)
{
    return (x - (x < 0 ? 65535 : 0)) / 65536;
}

static void test_every_row_is_exact(void **state)
{
    (void)state;
    int checked = 0;
    for (int q = NUMBER_POW5_MIN_Q; q <= NUMBER_POW5_MAX_Q; q++) {
        big power;
        big_set(&power, 1);
        for (int k = 0; k < (q < 0 ? -q : q); k++)
            big_mul_small(&power, 5);
        int length = big_bit_length(&power);
        uint64_t high = 0, low = 0;
        int b;
        if (q >= 0) {
            b = length - 1; /* 5^q in [2^b, 2^(b+1)) */
            for (int k = 0; k < 128; k++) {
                int bit = big_bit(&power, b - k);
                if (k < 64)
                    high = high << 1 | (uint64_t)bit;
                else
                    low = low << 1 | (uint64_t)bit;
            }
        } else {
            b = -length; /* 5^q in (2^(b - 1)... strictly between 2^b and 2^(b+1) */
            /* long division of 2^(127 + length) by 5^-q, bit by bit */
            big remainder;
            big_set(&remainder, 0);
            int dividend_bits = 128 + length;
            for (int k = 0; k < dividend_bits; k++) {
                big_shift_left_1(&remainder, k == 0);
                int quotient_bit = 0;
                if (big_compare(&remainder, &power) >= 0) {
                    big_subtract(&remainder, &power);
                    quotient_bit = 1;
                }
                int position = dividend_bits - 1 - k; /* bit of the quotient */
                if (position >= 64 && position < 128)
                    high |= (uint64_t)quotient_bit << (position - 64);
                else if (position < 64)
                    low |= (uint64_t)quotient_bit << position;
                else
                    assert_int_equal(quotient_bit, 0);
            }
            big zero;
            big_set(&zero, 0);
            if (big_compare(&remainder, &zero) != 0) { /* round up */
                low++;
                high += low == 0;
            }
        }
        assert_true(high >> 63 == 1);
        if (number_pow5[q - NUMBER_POW5_MIN_Q][0] != high ||
            number_pow5[q - NUMBER_POW5_MIN_Q][1] != low)
            fail_msg("row %d: table {%016llx, %016llx}, computed {%016llx, %016llx}", q,
                     (unsigned long long)number_pow5[q - NUMBER_POW5_MIN_Q][0],
                     (unsigned long long)number_pow5[q - NUMBER_POW5_MIN_Q][1],
                     (unsigned long long)high, (unsigned long long)low);
        /* number.c's b(q): floor(q * 152170 / 65536) */
        assert_int_equal(floor_div_65536(q * 152170), b);
        checked++;
    }
    assert_int_equal(checked, NUMBER_POW5_MAX_Q - NUMBER_POW5_MIN_Q + 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_row_is_exact),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
