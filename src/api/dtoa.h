/* dtoa.h - correctly rounded fixed-precision double -> text.
 *
 * dtoa_g writes exactly what printf("%.*g", precision, x) writes (glibc,
 * round to nearest, ties to even on the exact binary value), for every
 * double and precision 1..17, without calling printf on the common path:
 * the double's significand is multiplied by a 128-bit power of ten and the
 * digits are rounded from that exact-enough product; the rare cases the
 * product cannot decide (within 2^-70 of a rounding tie it cannot prove
 * exact) and precisions above 17 go through snprintf. Never allocates,
 * never reads the locale (the decimal point is always '.').
 */
#ifndef BVHD_API_DTOA_H
#define BVHD_API_DTOA_H

#include <stddef.h>

/* Room for any output of these functions, precision up to 31, plus a NUL. */
enum { DTOA_BUFFER_SIZE = 64 };

/* printf("%.*g", precision, x) into buf (at least DTOA_BUFFER_SIZE bytes),
 * NUL-terminated; returns its length. precision < 1 is taken as 1, above
 * 31 as 31. NaN and infinities print as printf prints them ("nan",
 * "-inf", ...). */
size_t dtoa_g(double x, int precision, char *buf);

/* The JSON number jansson's json_dumps writes for the real x with
 * JSON_REAL_PRECISION(precision) (0 means 17): dtoa_g's text, with ".0"
 * appended when it has neither '.' nor 'e', and the exponent without '+'
 * or leading zeros ("1e20", "1e-5", "-0.0", "100.0"). x must be finite
 * (JSON has no NaN or infinity); for a non-finite x this writes "null"
 * (what api/jsonw.h writes for one). Returns the length. */
size_t dtoa_json(double x, int precision, char *buf);

/* How many calls of this thread went to the snprintf path (for tests). */
unsigned long dtoa_slow_calls(void);

#endif
