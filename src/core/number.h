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

#endif
