/* dtoa.c - correctly rounded %.*g of doubles (see dtoa.h).
 *
 * Layers: the digits (exact integer arithmetic on the significand times a
 * 128-bit power of ten) -> the layout of %g (fixed or exponent form) ->
 * the two public spellings (printf's and jansson's).
 *
 * The digits. A finite nonzero |x| = m * 2^e2 with m a 64-bit integer whose
 * top bit is set. For P significant digits and decimal exponent K (10^K <=
 * |x| < 10^(K+1)) the digits are D = round(|x| * 10^q), q = P - 1 - K, an
 * integer of exactly P digits. The table holds 10^q as t * 2^b with
 * 2^127 <= t < 2^128 and t = floor(10^q / 2^b), so the exact product m * t
 * (192 bits) differs from m * 10^q / 2^b by less than m < 2^64: the value
 * v = |x| * 10^q lies in [m*t, m*t + m) * 2^(e2 + b). Its integer part is
 * the top bits of the product and its fraction the rest, known to within
 * 2^64 units out of at least 2^130: the rounding is decided unless the
 * fraction is within that of one half. When 10^q is exact (0 <= q <= 55,
 * 5^q < 2^128) the product is exact and a true tie rounds to even, as
 * glibc's printf does; an undecided case (a tie that the truncated table
 * cannot prove, about one in 2^60 of random inputs, or an exact tie of an
 * integer with q < 0) goes to snprintf.
 *
 * K is first estimated as floor(floor(log2 |x|) * log10 2), which is K or
 * K - 1; an integer part of P + 1 digits shows the second case, and the
 * digits are taken again with K + 1 (never divided down, which would round
 * twice).
 */
#include "api/dtoa.h"

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "api/dtoa_pow10.h"

typedef unsigned __int128 u128;

static _Thread_local unsigned long slow_calls;

unsigned long dtoa_slow_calls(void)
{
    return slow_calls;
}

static const uint64_t pow10_u64[20] = {
    1ULL, 10ULL, 100ULL, 1000ULL, 10000ULL, 100000ULL, 1000000ULL, 10000000ULL,
    100000000ULL, 1000000000ULL, 10000000000ULL, 100000000000ULL, 1000000000000ULL,
    10000000000000ULL, 100000000000000ULL, 1000000000000000ULL, 10000000000000000ULL,
    100000000000000000ULL, 1000000000000000000ULL, 10000000000000000000ULL,
};

/* ======================================================================
 * the digits
 * ====================================================================== */

/* The P (1..17) digits of |x| (finite, nonzero) correctly rounded: *digits
 * in [10^(P-1), 10^P) and *exponent10 = K, the decimal exponent of the
 * first digit after rounding. Returns 0, or -1 when the product cannot
 * decide (the caller takes the slow path). */
static int digits_of(uint64_t bits, int precision, uint64_t *digits, int *exponent10)
{
    uint64_t fraction = bits & ((1ULL << 52) - 1);
    int biased = (int)((bits >> 52) & 0x7ff);
    uint64_t m = biased ? fraction | (1ULL << 52) : fraction;
    int e2 = biased ? biased - 1075 : -1074;
    int lead = __builtin_clzll(m);
    m <<= lead;
    e2 -= lead;                             /* |x| = m * 2^e2, 2^63 <= m < 2^64 */
    int log2_floor = e2 + 63;
    /* floor(log2_floor * log10(2)) for |log2_floor| < 1700 (78913 / 2^18) */
    int k = (int)(((int64_t)log2_floor * 78913) >> 18);
    for (int attempt = 0; attempt < 2; attempt++) {
        int q = precision - 1 - k;
        if (q < DTOA_POW10_MIN || q > DTOA_POW10_MAX)
            return -1;
        uint64_t t_hi = dtoa_pow10[q - DTOA_POW10_MIN].hi;
        uint64_t t_lo = dtoa_pow10[q - DTOA_POW10_MIN].lo;
        int b = dtoa_pow10[q - DTOA_POW10_MIN].exp2;
        u128 low = (u128)m * t_lo, high = (u128)m * t_hi;
        uint64_t p_lo = (uint64_t)low;
        u128 middle = (low >> 64) + (uint64_t)high;
        uint64_t p_mid = (uint64_t)middle;
        uint64_t p_hi = (uint64_t)(high >> 64) + (uint64_t)(middle >> 64);
        int shift = -(e2 + b);              /* v = p * 2^-shift */
        if (shift < 130 || shift > 191)
            return -1;
        int hi_fraction_bits = shift - 128; /* 2 .. 63 */
        uint64_t integer = p_hi >> hi_fraction_bits;
        if (integer >= pow10_u64[precision]) {
            k++;                            /* the estimate was one low */
            continue;
        }
        if (integer < pow10_u64[precision - 1])
            return -1;                      /* cannot happen; stay safe */
        uint64_t f_hi = p_hi & ((1ULL << hi_fraction_bits) - 1);
        uint64_t half = 1ULL << (hi_fraction_bits - 1);
        u128 f_low = ((u128)p_mid << 64) | p_lo;
        int exact = q >= 0 && q <= 55;
        int up;
        if (f_hi < half - 1) {
            up = 0;
        } else if (f_hi == half - 1) {
            /* below one half unless the error can carry into it */
            if (!exact && f_low > ~(u128)0 - m)
                return -1;
            up = 0;
        } else if (f_hi == half) {
            if (f_low != 0)
                up = 1;
            else if (exact)
                up = (int)(integer & 1);    /* a true tie: to even */
            else
                return -1;
        } else {
            up = 1;
        }
        integer += (uint64_t)up;
        if (integer == pow10_u64[precision]) {
            integer = pow10_u64[precision - 1];
            k++;
        }
        *digits = integer;
        *exponent10 = k;
        return 0;
    }
    return -1;
}

/* ======================================================================
 * the layout of %g
 * ====================================================================== */

static const char digit_pairs[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

/* The 2 * PAIRS decimal digits of value (< 100^PAIRS, PAIRS 1..4) into
 * out, leading zeros included, two at a time without a division:
 * f = value * M with M = ceil(2^57 / 100^(PAIRS-1)) holds value /
 * 100^(PAIRS-1) in fixed point with 57 fraction bits, high by less than
 * value / 2^57 < 10^-9 of a unit. The integer part is the first pair; the
 * fraction times 100 gives the next pair, and so on. The fraction is a
 * multiple of 100^-(PAIRS-1) and the excess stays below that through the
 * multiplications by 100, so every floor is exact; f and each fraction
 * times 100 stay below 2^64. (Checked on every value below 10^8.) */
#define FRACTION_BITS 57
#define PUT_PAIR(out, f)                                                   \
    do {                                                                   \
        memcpy((out), digit_pairs + 2 * ((f) >> FRACTION_BITS), 2);        \
        (f) = ((f) & ((1ULL << FRACTION_BITS) - 1)) * 100u;                \
    } while (0)

static inline void put_digits8(char *out, uint32_t value)
{
    uint64_t f = (uint64_t)value * ((1ULL << FRACTION_BITS) / 1000000u + 1);
    PUT_PAIR(out, f);
    PUT_PAIR(out + 2, f);
    PUT_PAIR(out + 4, f);
    memcpy(out + 6, digit_pairs + 2 * (f >> FRACTION_BITS), 2);
}

static inline void put_digits4(char *out, uint32_t value)
{
    uint64_t f = (uint64_t)value * ((1ULL << FRACTION_BITS) / 100u + 1);
    PUT_PAIR(out, f);
    memcpy(out + 2, digit_pairs + 2 * (f >> FRACTION_BITS), 2);
}

/* The `count` (0..9) low decimal digits of value into out, leading zeros
 * included. */
static void put_digits(char *out, uint32_t value, int count)
{
    int i = count;
    while (i >= 2) {
        uint32_t pair = value % 100;
        value /= 100;
        out[i - 2] = digit_pairs[2 * pair];
        out[i - 1] = digit_pairs[2 * pair + 1];
        i -= 2;
    }
    if (i == 1)
        out[0] = (char)('0' + value % 10);
}

/* %g of sign, digits (precision of them) and exponent; json: jansson's
 * spelling. Returns the length; buf is NUL-terminated. */
static size_t layout(int negative, uint64_t digits, int exponent10, int precision, int json,
                     char *buf)
{
    /* The copies below move a fixed DIGITS_COPY bytes (no length-dependent
     * memcpy call per number): d has room for a copy from any digit, and
     * buf (DTOA_BUFFER_SIZE) for one at any place the text reaches; bytes
     * past the text's end are overwritten or left past its NUL. */
    enum { DIGITS_COPY = 17 };
    char d[2 * DIGITS_COPY + 2];
    if (precision > 8) { /* 8 digits at a time: no division per digit */
        uint32_t low = (uint32_t)(digits % 100000000u);
        put_digits8(d + precision - 8, low);
        uint32_t high = (uint32_t)(digits / 100000000u); /* precision - 8 <= 9 digits */
        if (precision == 16) {
            put_digits8(d, high);
        } else if (precision == 17) {
            d[0] = (char)('0' + high / 100000000u);
            put_digits8(d + 1, high % 100000000u);
        } else if (precision == 12) { /* POST /ik's */
            put_digits4(d, high);
        } else {
            put_digits(d, high, precision - 8);
        }
    } else if (precision == 8) {
        put_digits8(d, (uint32_t)digits);
    } else {
        put_digits(d, (uint32_t)digits, precision);
    }
    int count = precision;
    while (count > 1 && d[count - 1] == '0')
        count--;                            /* %g drops trailing zeros */
    char *p = buf;
    if (negative)
        *p++ = '-';
    int x = exponent10;
    if (x < -4 || x >= precision) {
        *p++ = d[0];
        if (count > 1) {
            *p++ = '.';
            memcpy(p, d + 1, DIGITS_COPY);
            p += count - 1;
        }
        *p++ = 'e';
        unsigned magnitude = (unsigned)(x < 0 ? -x : x);
        if (x < 0)
            *p++ = '-';
        else if (!json)
            *p++ = '+';
        if (magnitude >= 100) {
            *p++ = (char)('0' + magnitude / 100);
            magnitude %= 100;
            *p++ = (char)('0' + magnitude / 10);
        } else if (magnitude >= 10 || !json) {
            *p++ = (char)('0' + magnitude / 10);
        }
        *p++ = (char)('0' + magnitude % 10);
    } else if (x >= 0) {
        int integer_digits = x + 1;
        if (count <= integer_digits) {
            memcpy(p, d, DIGITS_COPY);
            p += count;
            memset(p, '0', DIGITS_COPY);
            p += integer_digits - count;
            if (json) {
                *p++ = '.';
                *p++ = '0';
            }
        } else {
            memcpy(p, d, DIGITS_COPY);
            p += integer_digits;
            *p++ = '.';
            memcpy(p, d + integer_digits, DIGITS_COPY);
            p += count - integer_digits;
        }
    } else {
        *p++ = '0';
        *p++ = '.';
        memcpy(p, "000", 3);               /* -x - 1 <= 3 zeros: x >= -4 */
        p += -x - 1;
        memcpy(p, d, DIGITS_COPY);
        p += count;
    }
    *p = '\0';
    return (size_t)(p - buf);
}

/* ======================================================================
 * the two spellings
 * ====================================================================== */

static int clamp_precision(int precision)
{
    return precision < 1 ? 1 : precision > 31 ? 31 : precision;
}

/* jansson's jsonp_dtostr fix-ups of a printf text: ".0" when there is no
 * '.' or 'e'; no '+' and no leading zeros in the exponent. */
static size_t json_fixup(char *buf, size_t length)
{
    char *e = strchr(buf, 'e');
    if (e == NULL) {
        if (strchr(buf, '.') == NULL) {
            buf[length++] = '.';
            buf[length++] = '0';
            buf[length] = '\0';
        }
        return length;
    }
    char *from = e + 1, *to = e + 1;
    if (*from == '-')
        *to++ = *from++;
    else if (*from == '+')
        from++;
    while (*from == '0' && from[1] != '\0')
        from++;
    memmove(to, from, strlen(from) + 1);
    return strlen(buf);
}

static size_t format(double x, int precision, int json, char *buf)
{
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    int negative = (int)(bits >> 63);
    uint64_t magnitude = bits & ~(1ULL << 63);
    if (magnitude >= 0x7ff0000000000000ULL) { /* NaN, infinity */
        if (json) {
            memcpy(buf, "null", 5);
            return 4;
        }
        return (size_t)snprintf(buf, DTOA_BUFFER_SIZE, "%.*g", precision, x);
    }
    if (magnitude == 0) {
        char *p = buf;
        if (negative)
            *p++ = '-';
        *p++ = '0';
        if (json) {
            *p++ = '.';
            *p++ = '0';
        }
        *p = '\0';
        return (size_t)(p - buf);
    }
    uint64_t digits;
    int exponent10;
    if (precision <= 17 && digits_of(magnitude, precision, &digits, &exponent10) == 0)
        return layout(negative, digits, exponent10, precision, json, buf);
    slow_calls++;
    size_t length = (size_t)snprintf(buf, DTOA_BUFFER_SIZE, "%.*g", precision, x);
    return json ? json_fixup(buf, length) : length;
}

size_t dtoa_g(double x, int precision, char *buf)
{
    return format(x, clamp_precision(precision), 0, buf);
}

/* format at POST /ik's precision with the precision a constant: the
 * compiler folds its branches and table reads (flatten inlines format). */
__attribute__((flatten)) static size_t format_json12(double x, char *buf)
{
    return format(x, 12, 1, buf);
}

size_t dtoa_json(double x, int precision, char *buf)
{
    if (precision == 12)
        return format_json12(x, buf);
    return format(x, precision == 0 ? 17 : clamp_precision(precision), 1, buf);
}
