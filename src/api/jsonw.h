/* jsonw.h - a small streaming JSON writer for bvhd's hot outputs.
 *
 * Writes compact JSON, byte for byte what jansson's json_dumps writes with
 * JSON_COMPACT | JSON_REAL_PRECISION(precision) for the same values in the
 * same order: reals through dtoa_json (api/dtoa.h), strings escaped as
 * jansson escapes them ('"', '\\', \b \f \n \r \t, other controls as
 * \u00XX, UTF-8 passed through). Two differences, where jansson would
 * refuse the value: a non-finite real is written as null, and a byte that
 * is not part of valid UTF-8 as \ufffd. So the output is always valid
 * JSON.
 *
 * Two modes. Fixed: into a caller buffer of `capacity` bytes, counting
 * what does not fit (the wire.h contract: jsonw_finish returns the length
 * the whole text needs; the caller uses the buffer only when that is <=
 * capacity). Growing: into a malloc'd buffer the writer grows, handed over
 * by jsonw_take. Commas and colons are placed by the writer; nesting is at
 * most JSONW_MAX_DEPTH. The text is not NUL-terminated except by
 * jsonw_take.
 */
#ifndef BVHD_API_JSONW_H
#define BVHD_API_JSONW_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

enum { JSONW_MAX_DEPTH = 64 };

typedef struct {
    char *buf;
    size_t capacity;
    size_t length;          /* bytes the text needs so far (may exceed capacity) */
    bool growing;           /* buf is the writer's (malloc'd) */
    bool failed;            /* out of memory, too deep, or unbalanced */
    bool after_key;         /* the next value follows a "key": */
    int precision;          /* of reals, as JSON_REAL_PRECISION (0: 17) */
    int depth;
    uint64_t has_items;     /* bit d: the container at depth d has an item */
} jsonw;

/* Into buf[0, capacity) (buf may be NULL when capacity is 0: measures). */
void jsonw_init(jsonw *w, char *buf, size_t capacity, int precision);
/* Into a buffer of its own, first `initial` bytes (grown as needed). */
void jsonw_init_growing(jsonw *w, size_t initial, int precision);

void jsonw_object_begin(jsonw *w);
void jsonw_object_end(jsonw *w);
void jsonw_array_begin(jsonw *w);
void jsonw_array_end(jsonw *w);
/* An object key (NUL-terminated); the next call writes its value. */
void jsonw_key(jsonw *w, const char *key);
/* A key given as its whole text, quotes and colon included ("\"name\":",
 * `length` bytes), for keys known to need no escaping: jsonw_key without
 * the scan. JSONW_KEY(w, "name") passes a literal's. */
void jsonw_key_quoted(jsonw *w, const char *quoted, size_t length);
#define JSONW_KEY(w, name) jsonw_key_quoted((w), "\"" name "\":", sizeof("\"" name "\":") - 1)
void jsonw_string(jsonw *w, const char *text);
void jsonw_real(jsonw *w, double value);
void jsonw_int(jsonw *w, long long value);
void jsonw_bool(jsonw *w, bool value);
void jsonw_null(jsonw *w);
/* `count` reals as one array [a,b,...]. */
void jsonw_reals(jsonw *w, const double *values, size_t count);
/* `count` reals as one array, like jsonw_reals, but where values[i] is bit
 * for bit known[i] its text is copied from `known_text` instead of
 * formatted: known_text holds the texts of known[0 .. count) at this
 * writer's precision, separated by one ',' each, and known_ends[i] -
 * ends_base is the offset just past the text of known[i]. */
void jsonw_reals_known(jsonw *w, const double *values, size_t count, const double *known,
                       const char *known_text, const unsigned *known_ends, unsigned ends_base);

/* An already encoded JSON value of `length` bytes, written as one value. */
void jsonw_raw(jsonw *w, const char *text, size_t length);

/* Writes again, as one value, `length` bytes of this writer's own text
 * from offset `from` (a value it wrote earlier: offsets are w->length
 * before and after). Returns false and writes nothing when those bytes
 * are not all in the buffer (fixed mode past capacity, or failed). */
bool jsonw_repeat(jsonw *w, size_t from, size_t length);

/* The length of the whole text, or 0 when the writer failed or a container
 * is still open. Fixed mode: the text is usable only when the result is
 * <= capacity. */
size_t jsonw_finish(jsonw *w);

/* Growing mode: the NUL-terminated text (caller frees) and its length in
 * *length_out, or NULL when the writer failed (nothing to free then). */
char *jsonw_take(jsonw *w, size_t *length_out);

/* Growing mode, giving up: frees the buffer. */
void jsonw_discard(jsonw *w);

#endif
