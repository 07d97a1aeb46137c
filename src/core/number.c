/* number.c - locale-independent decimal reading and writing. */
#include "number.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

static const double exact_powers_of_ten[23] = {
    1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
    1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
};

static inline int is_digit(char c) { return c >= '0' && c <= '9'; }

const char *number_parse(const char *text, const char *end, double *value)
{
    const char *p = text;
    int negative = 0;
    if (p < end && (*p == '-' || *p == '+')) {
        negative = *p == '-';
        p++;
    }
    uint64_t mantissa = 0;
    int significant = 0;   /* digits accumulated into mantissa */
    int dropped = 0;       /* integer digits past 19, each a factor of ten */
    int any_digit = 0;
    int exponent = 0;
    while (p < end && is_digit(*p)) {
        any_digit = 1;
        if (significant < 19) {
            if (mantissa != 0 || *p != '0') {
                mantissa = mantissa * 10 + (uint64_t)(*p - '0');
                significant++;
            }
        } else {
            dropped++;
        }
        p++;
    }
    if (p < end && *p == '.') {
        p++;
        while (p < end && is_digit(*p)) {
            any_digit = 1;
            if (significant < 19) {
                if (mantissa != 0 || *p != '0')
                    significant++;
                mantissa = mantissa * 10 + (uint64_t)(*p - '0');
                exponent--;
            }
            p++;
        }
    }
    if (!any_digit)
        return NULL;
    exponent += dropped;
    if (p < end && (*p == 'e' || *p == 'E')) {
        const char *q = p + 1;
        int exp_negative = 0;
        if (q < end && (*q == '-' || *q == '+')) {
            exp_negative = *q == '-';
            q++;
        }
        if (q >= end || !is_digit(*q))
            return NULL; /* "1e" or "1e+" is not a number */
        int e = 0;
        while (q < end && is_digit(*q)) {
            if (e < 100000)
                e = e * 10 + (*q - '0');
            q++;
        }
        exponent += exp_negative ? -e : e;
        p = q;
    }
    double result;
    if (mantissa == 0) {
        result = 0.0;
    } else if (mantissa <= (UINT64_C(1) << 53) && exponent >= -22 && exponent <= 22) {
        /* Clinger's fast path: both operands exact, one rounding */
        result = (double)mantissa;
        result = exponent < 0 ? result / exact_powers_of_ten[-exponent]
                              : result * exact_powers_of_ten[exponent];
    } else if (exponent > 330) {
        result = INFINITY;
    } else if (exponent < -360) {
        result = 0.0;
    } else {
        /* exact long double powers of ten (10^27 still fits the 64-bit
         * significand), applied in steps of at most 27 */
        static const long double long_powers[28] = {
            1e0L,  1e1L,  1e2L,  1e3L,  1e4L,  1e5L,  1e6L,  1e7L,  1e8L,  1e9L,
            1e10L, 1e11L, 1e12L, 1e13L, 1e14L, 1e15L, 1e16L, 1e17L, 1e18L, 1e19L,
            1e20L, 1e21L, 1e22L, 1e23L, 1e24L, 1e25L, 1e26L, 1e27L,
        };
        long double m = (long double)mantissa;
        int remaining = exponent < 0 ? -exponent : exponent;
        while (remaining > 0) {
            int step = remaining > 27 ? 27 : remaining;
            m = exponent < 0 ? m / long_powers[step] : m * long_powers[step];
            remaining -= step;
        }
        result = (double)m;
    }
    *value = negative ? -result : result;
    return p;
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
