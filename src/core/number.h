/* number.h - locale-independent decimal number reading and writing.
 *
 * strtod and printf follow the C locale of the process, and strtod is slow
 * for the millions of short decimals a BVH file holds. These functions read
 * and write '.'-decimal numbers whatever the locale.
 */
#ifndef BVHD_CORE_NUMBER_H
#define BVHD_CORE_NUMBER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* Read a decimal number [+-]? (D+ [. D*] | . D+) ([eE] [+-]? D+)? starting
 * at `text` and ending no later than `end` (never reads a byte at or past
 * `end`; the text need not be terminated). Returns a pointer just past it,
 * or NULL when no number starts there. The result is the correctly rounded
 * double, ties to even, the same bits strtod gives in the "C" locale:
 * up to 19 significant digits go through Clinger's exact fast path (2^53,
 * exponents within +-22) or the Eisel-Lemire method (a 128-bit power of
 * five, the high bits of the product); more digits are decided from the
 * first 19 when truncating and rounding them up give the same double. The
 * rare value those cannot decide (within 2^-64 relative of a midpoint
 * between two doubles, or subnormal) goes through the C library's strtod
 * with the locale's decimal point swapped in, so the result never depends
 * on the locale. Tokens of over 120 bytes that reach that path are
 * computed in long double, within one unit in the last place. Overflow
 * yields +-inf (callers refuse non-finite values); underflow +-0. */
const char *number_parse(const char *text, const char *end, double *value);

/* Whether [text, end) is the start of a number as number_parse reads it,
 * possibly all of one: "", "-", "+", ".", "-.", "1e" and "1e-" are, "1.5.3",
 * "1e5e" and "-x" are not. A token that fails to parse but passes this at
 * the very end of an input is a number cut short there. */
bool number_is_prefix(const char *text, const char *end);

/* Read a non-negative decimal integer of at most 18 digits; returns a
 * pointer past it or NULL. */
const char *number_parse_count(const char *text, const char *end, long long *value);

/* Write `value` with the fewest significant digits (15, then 17) that
 * number_parse reads back exactly, using '.' whatever the locale. Returns
 * the length written (buffer of at least 32 bytes). Negative zero is
 * written as "-0". */
int number_format(char *buffer, size_t size, double value);

/* The common short form of number_parse, inline for loops that read
 * millions of values: [-]D{0,7}[.D{0,7}] with at least one digit and at
 * most 15 bytes, followed by a whitespace byte (' ', \t, \n, \v, \f, \r).
 * Returns a pointer to that whitespace byte and sets *value to the same
 * double number_parse gives (at most 14 digits and a power of ten of at
 * most 7: one exact integer, one correctly rounded division). Returns NULL
 * for anything else (longer runs of digits, '+', an exponent, a number
 * ending at `end` or not followed by whitespace, fewer than 17 bytes
 * from `text` to `end`): the caller then calls number_parse, which reads
 * every form. Never reads a byte at or past `end`. Defined below. */
#if defined(__GNUC__) || defined(__clang__)
#define NUMBER_ALWAYS_INLINE __attribute__((always_inline))
#else
#define NUMBER_ALWAYS_INLINE
#endif
static inline NUMBER_ALWAYS_INLINE const char *number_parse_short(const char *text, const char *end,
                                                                  double *value);

/* ======================================================================
 * inline definitions: digit runs eight bytes at a time (SWAR)
 * ====================================================================== */

/* Eight bytes at p (all inside the buffer) as a little-endian word: the
 * byte at p is the lowest. */
static inline uint64_t number_load_eight(const char *p)
{
    uint64_t word;
    memcpy(&word, p, sizeof word);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
    word = __builtin_bswap64(word);
#endif
    return word;
}

/* One byte per byte of `word`: zero where the byte is an ASCII digit, not
 * zero elsewhere (for the bytes up to and including the first non-digit;
 * later ones may be wrong). A byte is a digit when its high nibble is 3
 * and still 3 after adding 6 (its low nibble is at most 9); the sum's
 * carry out of a byte needs that byte at 0xFA or more, a non-digit, and
 * only disturbs the bytes after it. */
static inline uint64_t number_non_digit_marks(uint64_t word)
{
    const uint64_t high = UINT64_C(0xF0F0F0F0F0F0F0F0);
    return ((word & high) | (((word + UINT64_C(0x0606060606060606)) & high) >> 4)) ^
           UINT64_C(0x3333333333333333);
}

/* The value of eight digit values 0-9, one per byte, the first in the
 * lowest byte. Pairs of digits combine in every byte (d0*10 + d1), pairs
 * of pairs in 16-bit lanes, then the two 4-digit halves. */
static inline uint64_t number_eight_digit_values(uint64_t word)
{
    word = (word * 10 + (word >> 8)) & UINT64_C(0x00FF00FF00FF00FF);
    word = (word * 100 + (word >> 16)) & UINT64_C(0x0000FFFF0000FFFF);
    return (word * 10000 + (word >> 32)) & UINT64_C(0xFFFFFFFF);
}

/* The top bit of each byte of `word` below '!' (0x21: the whitespace
 * bytes and other control bytes), for the bytes up to and including the
 * first such byte; zero when there is none. A borrow of the subtraction
 * leaves only such a byte, and only reaches the bytes after it. */
static inline uint64_t number_low_byte_marks(uint64_t word)
{
    return (word - UINT64_C(0x2121212121212121)) & ~word & UINT64_C(0x8080808080808080);
}

/* Index of the lowest non-zero byte of x (x != 0). */
static inline int number_first_marked_byte(uint64_t x)
{
#if defined(__GNUC__) || defined(__clang__)
    return __builtin_ctzll(x) >> 3;
#else
    int n = 0;
    while (!(x & 0xFF)) {
        x >>= 8;
        n++;
    }
    return n;
#endif
}

/* The value of the first `count` (1-8) ASCII digits of `word` (lowest byte
 * first). A byte past them may borrow when '0' is taken away, but a borrow
 * only moves up, into bytes the shift then drops. */
static inline uint64_t number_digits_value(uint64_t word, int count)
{
    uint64_t digits = (word - UINT64_C(0x3030303030303030)) << (8 * (8 - count));
    return number_eight_digit_values(digits);
}

/* The low `count` (0-7) bytes of word. */
static inline uint64_t number_low_bytes(uint64_t word, int count)
{
    return word & ((UINT64_C(1) << (8 * count)) - 1);
}

/* Whether c is one of the six whitespace bytes the BVH grammar separates
 * words with. */
static inline bool number_is_space_byte(unsigned char c)
{
    return c <= ' ' && ((UINT64_C(0x100003E00) >> c) & 1);
}

static inline NUMBER_ALWAYS_INLINE const char *number_parse_short(const char *text, const char *end,
                                                                  double *value)
{
    static const double powers[8] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7};
    static const uint64_t scales[8] = {1, 10, 100, 1000, 10000, 100000, 1000000, 10000000};
    /* In a loop over values the next value's start depends on where this
     * one stops, so that is found first and alone: the first byte below
     * '!' in the 16 bytes at text, from two loads at text. The digits are
     * read off that chain (a '.' or not, the fraction loaded at the '.' +
     * 1 or at the integer's end, where it then starts with the stop byte),
     * and must end exactly at the stop. */
    if (end - text < 17)
        return NULL;
    uint64_t head = number_load_eight(text), tail = number_load_eight(text + 8);
    uint64_t head_stops = number_low_byte_marks(head), tail_stops = number_low_byte_marks(tail);
    if ((head_stops | tail_stops) == 0)
        return NULL;                                    /* 16 bytes without a space */
    const char *stop = text + (head_stops ? number_first_marked_byte(head_stops)
                                          : 8 + number_first_marked_byte(tail_stops));
    bool negative = *text == '-';
    const char *p = text + negative;
    uint64_t word = negative ? (head >> 8) | (tail << 56) : head;
    uint64_t marks = number_non_digit_marks(word);
    if (marks == 0)
        return NULL;                                    /* 8 or more integer digits */
    int integer_digits = number_first_marked_byte(marks);
    bool point = (unsigned char)(word >> (8 * integer_digits)) == '.';
    const char *fraction = p + integer_digits + point;  /* at most text + 9 */
    uint64_t fraction_word = number_load_eight(fraction);
    uint64_t fraction_marks = number_non_digit_marks(fraction_word);
    if (fraction_marks == 0)
        return NULL;                                    /* 8 or more fraction digits */
    int fraction_digits = number_first_marked_byte(fraction_marks);
    int digits = integer_digits + fraction_digits;
    if (fraction + fraction_digits != stop || digits == 0 ||
        !number_is_space_byte((unsigned char)*stop))
        return NULL;                                    /* "1x", "1e5", "-", "." */
    uint64_t w;
    if (digits <= 8) {
        /* both runs side by side in one word, the '.' left out */
        w = number_digits_value(number_low_bytes(word, integer_digits) |
                                fraction_word << (8 * integer_digits), digits);
    } else {
        w = number_digits_value(word, integer_digits) * scales[fraction_digits] +
            number_digits_value(fraction_word, fraction_digits);
    }
    /* w < 10^14 and 10^fraction_digits are exact: one rounding (and no
     * division for whole numbers, which whole rows of zeros are) */
    double result = (double)w;
    if (fraction_digits)
        result /= powers[fraction_digits];
    *value = negative ? -result : result;
    return stop;
}

#endif
