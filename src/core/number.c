/* number.c - locale-independent decimal reading and writing. */
#include "number.h"

#include <locale.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "number_pow5.h"

static const double exact_powers_of_ten[23] = {
    1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
    1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
};

static inline int is_digit(char c) { return c >= '0' && c <= '9'; }

/* Correctly rounded conversion for what the fast path cannot do exactly
 * (more than 2^53 in the significand or a large exponent): the C library's
 * strtod, which rounds correctly, fed a copy whose decimal point is the one
 * of the current locale, so the result does not depend on the locale.
 * Tokens longer than the buffer (over 120 bytes) are computed in long
 * double instead, within one unit in the last place. */
static double slow_path(const char *start, const char *end, int negative)
{
    char buffer[128];
    size_t length = (size_t)(end - start);
    const char *point = localeconv()->decimal_point;
    size_t point_length = strlen(point);
    if (length + point_length < sizeof buffer) {
        size_t n = 0;
        for (const char *c = start; c < end; c++) {
            if (*c == '.') {
                memcpy(buffer + n, point, point_length);
                n += point_length;
            } else {
                buffer[n++] = *c;
            }
        }
        buffer[n] = '\0';
        double v = strtod(buffer, NULL);
        return v; /* sign included in the copy */
    }
    /* very long token: digits into a long double, scaled by exact powers */
    long double m = 0.0L;
    int exponent = 0, seen_point = 0;
    const char *c = start;
    if (*c == '+' || *c == '-')
        c++;
    for (; c < end && ((*c >= '0' && *c <= '9') || *c == '.'); c++) {
        if (*c == '.') {
            seen_point = 1;
            continue;
        }
        if (m < 1e19L) {
            m = m * 10.0L + (*c - '0');
            if (seen_point)
                exponent--;
        } else if (!seen_point) {
            exponent++;
        }
    }
    if (c < end && (*c == 'e' || *c == 'E')) {
        /* the exponent ends at `end` too: the text need not be terminated,
         * so no atoi/strtol here (they read on to a NUL) */
        c++;
        int exp_negative = 0;
        if (c < end && (*c == '+' || *c == '-')) {
            exp_negative = *c == '-';
            c++;
        }
        int e = 0;
        for (; c < end && is_digit(*c); c++)
            if (e < 100000)
                e = e * 10 + (*c - '0');
        exponent += exp_negative ? -e : e;
    }
    long double scale = powl(10.0L, (long double)(exponent < 0 ? -exponent : exponent));
    double v = (double)(exponent < 0 ? m / scale : m * scale);
    return negative ? -v : v;
}

/* ======================================================================
 * Eisel-Lemire: a decimal w * 10^q with w < 2^64 to the nearest double
 * ====================================================================== */

#if defined(__SIZEOF_INT128__)
__extension__ typedef unsigned __int128 wide_product;
/* The 128-bit product a * b as its high and low 64-bit halves. */
static inline uint64_t multiply_64(uint64_t a, uint64_t b, uint64_t *low)
{
    wide_product product = (wide_product)a * b;
    *low = (uint64_t)product;
    return (uint64_t)(product >> 64);
}
#else
static inline uint64_t multiply_64(uint64_t a, uint64_t b, uint64_t *low)
{
    uint64_t a_lo = (uint32_t)a, a_hi = a >> 32, b_lo = (uint32_t)b, b_hi = b >> 32;
    uint64_t lo_lo = a_lo * b_lo, hi_lo = a_hi * b_lo, lo_hi = a_lo * b_hi, hi_hi = a_hi * b_hi;
    uint64_t middle = (lo_lo >> 32) + (uint32_t)hi_lo + lo_hi;
    *low = (middle << 32) | (uint32_t)lo_lo;
    return hi_hi + (hi_lo >> 32) + (middle >> 32);
}
#endif

static inline int leading_zeros_64(uint64_t x) /* x != 0 */
{
#if defined(__GNUC__) || defined(__clang__)
    return __builtin_clzll(x);
#else
    int n = 0;
    while (!(x >> 63)) {
        x <<= 1;
        n++;
    }
    return n;
#endif
}

/* Round w * 10^q (w != 0, q within the table) to the nearest double, ties
 * to even, as Lemire describes ("Number Parsing at a Gigabyte per Second",
 * 2021), with the product taken in full. Returns true and sets *result when
 * the 192-bit product decides the rounding; false when the value lies too
 * near a midpoint between two doubles to tell, or the result is subnormal
 * (both rare): the caller then takes the exact slow path.
 *
 * With w' = w << l (top bit set) and T = T(q) from number_pow5.h,
 * w * 10^q = w' * T * 2^(b + q - l - 127) up to the error of T, and the
 * exact product P = w' * T (in [2^190, 2^192), three words p2:p1:p0) is
 * within 2^64 of the true scaled value (|T - exact| < 1 and w' < 2^64; no
 * error at all for 0 <= q <= 55, where T is exact). The 53 bits under P's
 * top bit are the significand; what lies below decides the rounding, and
 * only a remainder within 2^64 of the midpoint leaves it open. */
static bool eisel_lemire(uint64_t w, int q, double *result)
{
    int l = leading_zeros_64(w);
    uint64_t normalized = w << l;
    const uint64_t *t = number_pow5[q - NUMBER_POW5_MIN_Q];
    uint64_t a_lo, b_lo;
    uint64_t a_hi = multiply_64(normalized, t[0], &a_lo);
    uint64_t b_hi = multiply_64(normalized, t[1], &b_lo);
    uint64_t p0 = b_lo, p1 = a_lo + b_hi;
    uint64_t p2 = a_hi + (p1 < b_hi);
    int top = (int)(p2 >> 63);
    int shift = 10 + top;                   /* bits of p2 under the significand */
    uint64_t significand = p2 >> shift;     /* in [2^52, 2^53) */
    uint64_t rest = p2 & ((UINT64_C(1) << shift) - 1);
    uint64_t half = UINT64_C(1) << (shift - 1);
    bool exact = q >= 0 && q <= 55;
    if (!exact && ((rest == half && (p1 == 0 || (p1 == 1 && p0 == 0))) ||
                   (rest == half - 1 && p1 == UINT64_MAX)))
        return false;
    bool up = rest > half || (rest == half && ((p1 | p0) != 0 || (significand & 1)));
    significand += up;
    /* the double is significand * 2^(shift + 1 + b + q - l); b = floor(q log2 5) */
    int b = (q * 152170 + 65536 * 1024) / 65536 - 1024;
    int biased = shift + 1 + b + q - l + 52 + 1023;
    if (significand >> 53) {                /* rounded up to the next power of two */
        significand >>= 1;
        biased++;
    }
    if (biased <= 0)
        return false;                       /* subnormal: the slow path rounds it */
    if (biased >= 2047) {
        *result = INFINITY;
        return true;
    }
    uint64_t bits = ((uint64_t)biased << 52) | (significand & ((UINT64_C(1) << 52) - 1));
    memcpy(result, &bits, sizeof bits);
    return true;
}

/* ======================================================================
 * number_parse
 * ====================================================================== */

/* number_load_eight, number_non_digit_marks and number_eight_digit_values
 * are in number.h, shared with number_parse_short. */

static const uint64_t powers_of_ten_u64[9] = {
    1, 10, 100, 1000, 10000, 100000, 1000000, 10000000, 100000000,
};

/* Digits from p into *w (wrapping past 19 digits: the caller counts); the
 * first non-digit or `end` stops it. Eight bytes at a time while eight lie
 * before `end`: the run of digits they start with is found from the
 * non-digit marks and converted at once, shifted up so the bytes past it
 * act as leading zeros. Bytes at or past `end` are never read. */
static inline const char *read_digits(const char *p, const char *end, uint64_t *w)
{
    uint64_t v = *w;
    while (end - p >= 8) {
        uint64_t word = number_load_eight(p);
        uint64_t marks = number_non_digit_marks(word);
        if (marks == 0) {
            v = v * 100000000 + number_eight_digit_values(word - UINT64_C(0x3030303030303030));
            p += 8;
            continue;
        }
        int run = number_first_marked_byte(marks); /* digits before the first non-digit */
        if (run > 0) {
            /* below the first non-digit no byte borrows in the subtraction */
            uint64_t digits = (word - UINT64_C(0x3030303030303030)) << (8 * (8 - run));
            v = v * powers_of_ten_u64[run] + number_eight_digit_values(digits);
            p += run;
        }
        *w = v;
        return p;
    }
    while (p < end && is_digit(*p)) {
        v = v * 10 + (uint64_t)(*p - '0');
        p++;
    }
    *w = v;
    return p;
}

/* The first 19 significant digits of [digits, digits_end) (a '.' among
 * them is skipped) into *w, and the power of ten of the last one taken
 * relative to the last digit of the text in *dropped. */
static uint64_t leading_19_digits(const char *digits, const char *digits_end, int64_t *dropped)
{
    uint64_t w = 0;
    int taken = 0;
    int64_t left = 0;
    for (const char *c = digits; c < digits_end; c++) {
        if (*c == '.')
            continue;
        if (taken < 19) {
            if (w != 0 || *c != '0') {
                w = w * 10 + (uint64_t)(*c - '0');
                taken++;
            }
        } else {
            left++;
        }
    }
    *dropped = left;
    return w;
}

const char *number_parse(const char *text, const char *end, double *value)
{
    const char *p = text;
    bool negative = false;
    if (p < end && (*p == '-' || *p == '+')) {
        negative = *p == '-';
        p++;
    }
    const char *digits = p;
    uint64_t w = 0;
    p = read_digits(p, end, &w);
    int64_t digit_count = p - digits;
    int64_t exponent = 0;
    if (p < end && *p == '.') {
        const char *fraction = ++p;
        p = read_digits(p, end, &w);
        exponent = -(int64_t)(p - fraction);
        digit_count += p - fraction;
    }
    if (digit_count == 0)
        return NULL;
    const char *digits_end = p;
    if (p < end && (*p == 'e' || *p == 'E')) {
        const char *q = p + 1;
        bool exp_negative = false;
        if (q < end && (*q == '-' || *q == '+')) {
            exp_negative = *q == '-';
            q++;
        }
        if (q >= end || !is_digit(*q))
            return NULL; /* "1e" or "1e+" is not a number */
        int64_t e = 0;
        while (q < end && is_digit(*q)) {
            if (e < 100000000)
                e = e * 10 + (*q - '0');
            q++;
        }
        exponent += exp_negative ? -e : e;
        p = q;
    }
    double result;
    if (digit_count > 19) {
        /* maybe more than 19 significant digits: count them again */
        const char *first = digits;
        while (first < digits_end && (*first == '0' || *first == '.'))
            first++;
        int64_t significant = 0;
        for (const char *c = first; c < digits_end; c++)
            significant += *c != '.';
        if (significant > 19) {
            int64_t dropped;
            w = leading_19_digits(first, digits_end, &dropped);
            exponent += dropped;
            /* the value lies in [w, w + 1) * 10^q: when both ends round
             * to the same double, so does everything between */
            double low, high;
            if (exponent >= NUMBER_POW5_MIN_Q && exponent <= NUMBER_POW5_MAX_Q &&
                eisel_lemire(w, (int)exponent, &low) && eisel_lemire(w + 1, (int)exponent, &high) &&
                low == high) {
                *value = negative ? -low : low;
                return p;
            }
            *value = slow_path(text, p, negative);
            return p;
        }
    }
    if (w == 0) {
        result = 0.0;
    } else if (w <= (UINT64_C(1) << 53) && exponent >= -22 && exponent <= 22) {
        /* Clinger's fast path: both operands exact, one rounding */
        result = (double)w;
        result = exponent < 0 ? result / exact_powers_of_ten[-exponent]
                              : result * exact_powers_of_ten[exponent];
    } else if (exponent > NUMBER_POW5_MAX_Q) {
        result = INFINITY;
    } else if (exponent < NUMBER_POW5_MIN_Q) {
        result = 0.0;
    } else if (!eisel_lemire(w, (int)exponent, &result)) {
        *value = slow_path(text, p, negative);
        return p;
    }
    *value = negative ? -result : result;
    return p;
}

bool number_is_prefix(const char *text, const char *end)
{
    const char *p = text;
    if (p < end && (*p == '-' || *p == '+'))
        p++;
    int digits = 0;
    while (p < end && is_digit(*p))
        p++, digits++;
    if (p < end && *p == '.') {
        p++;
        while (p < end && is_digit(*p))
            p++, digits++;
    }
    if (p == end)
        return true; /* "", "-", ".", "-.", "12", "1." */
    if (digits == 0 || (*p != 'e' && *p != 'E'))
        return false;
    p++;
    if (p < end && (*p == '-' || *p == '+'))
        p++;
    while (p < end && is_digit(*p))
        p++;
    return p == end; /* "1e", "1e-", "1e5" */
}

const char *number_parse_count(const char *text, const char *end, long long *value)
{
    const char *p = text;
    long long v = 0;
    int digits = 0;
    while (p < end && is_digit(*p)) {
        if (digits >= 18)
            return NULL;
        v = v * 10 + (*p - '0');
        digits++;
        p++;
    }
    if (digits == 0)
        return NULL;
    *value = v;
    return p;
}

/* snprintf("%.*g") and turn a locale's decimal comma back into a point. */
static int format_with_precision(char *buffer, size_t size, double value, int precision)
{
    int n = snprintf(buffer, size, "%.*g", precision, value);
    for (int i = 0; i < n && (size_t)i < size; i++)
        if (buffer[i] == ',')
            buffer[i] = '.';
    return n;
}

int number_format(char *buffer, size_t size, double value)
{
    if (value == 0.0)
        return snprintf(buffer, size, signbit(value) ? "-0" : "0");
    int n = format_with_precision(buffer, size, value, 15);
    double back;
    if (n > 0 && (size_t)n < size && number_parse(buffer, buffer + n, &back) && back == value)
        return n;
    return format_with_precision(buffer, size, value, 17);
}
