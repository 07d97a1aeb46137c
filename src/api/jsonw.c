/* jsonw.c - the streaming JSON writer (see jsonw.h). */
#include "api/jsonw.h"

#include <stdlib.h>
#include <string.h>

#include "api/dtoa.h"

/* ---- bytes -------------------------------------------------------------- */

/* room's growing part: `need` bytes do not fit. */
static char *room_grow(jsonw *w, size_t need)
{
    if (!w->growing || w->failed)
        return NULL;
    size_t capacity = w->capacity ? w->capacity : 256;
    while (capacity < w->length + need + 1)
        capacity *= 2;
    char *grown = realloc(w->buf, capacity);
    if (grown == NULL) {
        w->failed = true;
        return NULL;
    }
    w->buf = grown;
    w->capacity = capacity - 1; /* one byte kept for jsonw_take's NUL */
    return w->buf + w->length;
}

/* Room for `need` more bytes at buf + length: the pointer, or NULL when
 * they do not fit (fixed mode: counted only) or memory ran out. */
static inline char *room(jsonw *w, size_t need)
{
    if (w->length + need <= w->capacity)
        return w->buf + w->length;
    return room_grow(w, need);
}

static void put_slow(jsonw *w, const char *bytes, size_t count)
{
    char *p = room(w, count);
    if (p)
        memcpy(p, bytes, count);
    else if (!w->growing && w->length < w->capacity) /* the part that fits */
        memcpy(w->buf + w->length, bytes, w->capacity - w->length);
    w->length += count;
}

/* The common case inline: the bytes fit. */
static inline void put(jsonw *w, const char *bytes, size_t count)
{
    if (w->length + count <= w->capacity) {
        memcpy(w->buf + w->length, bytes, count);
        w->length += count;
    } else {
        put_slow(w, bytes, count);
    }
}

static inline void put_char(jsonw *w, char c)
{
    if (w->length < w->capacity || room(w, 1))
        w->buf[w->length] = c;
    w->length++;
}

/* ---- structure ------------------------------------------------------------ */

/* Before a value: the comma between items (not after a key). */
static inline void value_start(jsonw *w)
{
    if (w->after_key) {
        w->after_key = false;
        return;
    }
    uint64_t bit = 1ULL << (w->depth & 63);
    if (w->depth > 0 && (w->has_items & bit))
        put_char(w, ',');
    w->has_items |= bit;
}

static void container_open(jsonw *w, char c)
{
    value_start(w);
    if (w->depth + 1 >= JSONW_MAX_DEPTH) {
        w->failed = true;
        return;
    }
    put_char(w, c);
    w->depth++;
    w->has_items &= ~(1ULL << w->depth);
}

static void container_close(jsonw *w, char c)
{
    if (w->depth <= 0 || w->after_key) {
        w->failed = true;
        return;
    }
    w->depth--;
    put_char(w, c);
}

void jsonw_init(jsonw *w, char *buf, size_t capacity, int precision)
{
    memset(w, 0, sizeof *w);
    w->buf = buf;
    w->capacity = buf ? capacity : 0;
    w->precision = precision;
}

void jsonw_init_growing(jsonw *w, size_t initial, int precision)
{
    memset(w, 0, sizeof *w);
    w->growing = true;
    w->precision = precision;
    w->buf = malloc(initial + 1);
    if (w->buf)
        w->capacity = initial;
    else
        w->failed = true;
}

void jsonw_object_begin(jsonw *w) { container_open(w, '{'); }
void jsonw_object_end(jsonw *w) { container_close(w, '}'); }
void jsonw_array_begin(jsonw *w) { container_open(w, '['); }
void jsonw_array_end(jsonw *w) { container_close(w, ']'); }

/* ---- strings --------------------------------------------------------------- */

/* Length of the valid UTF-8 sequence at s (RFC 3629: no overlongs, no
 * surrogates, nothing past U+10FFFF), or 0 when it is not one. */
static size_t utf8_sequence(const unsigned char *s)
{
    unsigned c = s[0];
    if (c < 0x80)
        return 1;
    if (c >= 0xc2 && c <= 0xdf)
        return (s[1] & 0xc0) == 0x80 ? 2 : 0;
    if (c >= 0xe0 && c <= 0xef) {
        unsigned lo = c == 0xe0 ? 0xa0 : 0x80, hi = c == 0xed ? 0x9f : 0xbf;
        return s[1] >= lo && s[1] <= hi && (s[2] & 0xc0) == 0x80 ? 3 : 0;
    }
    if (c >= 0xf0 && c <= 0xf4) {
        unsigned lo = c == 0xf0 ? 0x90 : 0x80, hi = c == 0xf4 ? 0x8f : 0xbf;
        return s[1] >= lo && s[1] <= hi && (s[2] & 0xc0) == 0x80 && (s[3] & 0xc0) == 0x80
                   ? 4
                   : 0;
    }
    return 0;
}

/* Bytes written as they are inside a JSON string: ASCII from 0x20 up but
 * '"' and '\\' (1), the rest 0 (NUL ends the text). */
#define ONES16 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1
static const unsigned char plain_byte[256] = {
    [0x20] = 1, 1, 0 /* '"' */, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1,
    ONES16, ONES16,
    1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0 /* '\\' */, 1, 1, 1,
    ONES16, ONES16,
};
#undef ONES16

/* The string `text`, quoted and escaped, then `suffix` when not NUL (the
 * ':' after a key). */
static void put_string_then(jsonw *w, const char *text, char suffix)
{
    static const char hex[] = "0123456789ABCDEF";
    const unsigned char *s = (const unsigned char *)text;
    while (plain_byte[*s])
        s++;
    size_t plain = (size_t)(s - (const unsigned char *)text);
    if (*s == '\0') { /* nothing to escape (names and keys): one copy */
        size_t total = plain + 2 + (suffix != '\0');
        char *p = room(w, total);
        if (p) {
            p[0] = '"';
            memcpy(p + 1, text, plain);
            p[plain + 1] = '"';
            if (suffix)
                p[plain + 2] = suffix;
            w->length += total;
            return;
        }
    }
    s = (const unsigned char *)text;
    put_char(w, '"');
    while (*s) {
        const unsigned char *run = s;
        while (*s >= 0x20 && *s < 0x80 && *s != '"' && *s != '\\')
            s++;
        if (s > run)
            put(w, (const char *)run, (size_t)(s - run));
        if (*s == '\0')
            break;
        if (*s >= 0x80) {
            size_t n = utf8_sequence(s);
            if (n) {
                put(w, (const char *)s, n);
                s += n;
            } else {
                put(w, "\\ufffd", 6);
                s++;
            }
            continue;
        }
        char escape[6] = {'\\', 0, 0, 0, 0, 0};
        size_t n = 2;
        switch (*s) {
        case '"': escape[1] = '"'; break;
        case '\\': escape[1] = '\\'; break;
        case '\b': escape[1] = 'b'; break;
        case '\f': escape[1] = 'f'; break;
        case '\n': escape[1] = 'n'; break;
        case '\r': escape[1] = 'r'; break;
        case '\t': escape[1] = 't'; break;
        default:
            escape[1] = 'u';
            escape[2] = '0';
            escape[3] = '0';
            escape[4] = hex[*s >> 4];
            escape[5] = hex[*s & 15];
            n = 6;
        }
        put(w, escape, n);
        s++;
    }
    put_char(w, '"');
    if (suffix)
        put_char(w, suffix);
}

void jsonw_key(jsonw *w, const char *key)
{
    if (w->after_key || w->depth <= 0) {
        w->failed = true;
        return;
    }
    value_start(w);
    put_string_then(w, key, ':');
    w->after_key = true;
}

void jsonw_key_quoted(jsonw *w, const char *quoted, size_t length)
{
    if (w->after_key || w->depth <= 0) {
        w->failed = true;
        return;
    }
    value_start(w);
    put(w, quoted, length);
    w->after_key = true;
}

void jsonw_string(jsonw *w, const char *text)
{
    value_start(w);
    put_string_then(w, text, '\0');
}

/* ---- numbers and the rest ----------------------------------------------- */

static inline void put_real(jsonw *w, double value)
{
    char *p = room(w, DTOA_BUFFER_SIZE);
    if (p) {
        w->length += dtoa_json(value, w->precision, p);
        return;
    }
    char text[DTOA_BUFFER_SIZE];
    put(w, text, dtoa_json(value, w->precision, text));
}

void jsonw_real(jsonw *w, double value)
{
    value_start(w);
    put_real(w, value);
}

void jsonw_reals(jsonw *w, const double *values, size_t count)
{
    jsonw_array_begin(w);
    for (size_t i = 0; i < count; i++) {
        if (i)
            put_char(w, ',');
        put_real(w, values[i]);
    }
    if (count)
        w->has_items |= 1ULL << (w->depth & 63);
    jsonw_array_end(w);
}

void jsonw_reals_known(jsonw *w, const double *values, size_t count, const double *known,
                       const char *known_text, const unsigned *known_ends, unsigned ends_base)
{
    jsonw_array_begin(w);
    {
        /* each run of known values is one copy of their texts, commas
         * included (all known: the whole array in one copy) */
        unsigned from = 0; /* where the text of known[i] starts */
        for (size_t i = 0; i < count;) {
            if (i)
                put_char(w, ',');
            size_t k = i;
            while (k < count && memcmp(&values[k], &known[k], sizeof *values) == 0)
                k++;
            if (k > i) {
                unsigned end = known_ends[k - 1] - ends_base;
                put(w, known_text + from, end - from);
                from = end + 1;
                i = k;
            } else {
                put_real(w, values[i]);
                from = known_ends[i] - ends_base + 1;
                i++;
            }
        }
    }
    if (count)
        w->has_items |= 1ULL << (w->depth & 63);
    jsonw_array_end(w);
}

void jsonw_int(jsonw *w, long long value)
{
    value_start(w);
    char text[24];                 /* digits written backwards from the end */
    char *p = text + sizeof text;
    unsigned long long magnitude = value < 0 ? 0ULL - (unsigned long long)value
                                             : (unsigned long long)value;
    do {
        *--p = (char)('0' + magnitude % 10);
        magnitude /= 10;
    } while (magnitude);
    if (value < 0)
        *--p = '-';
    put(w, p, (size_t)(text + sizeof text - p));
}

void jsonw_bool(jsonw *w, bool value)
{
    value_start(w);
    put(w, value ? "true" : "false", value ? 4 : 5);
}

void jsonw_null(jsonw *w)
{
    value_start(w);
    put(w, "null", 4);
}

void jsonw_raw(jsonw *w, const char *text, size_t length)
{
    value_start(w);
    put(w, text, length);
}

bool jsonw_repeat(jsonw *w, size_t from, size_t length)
{
    if (w->failed || from > w->length || length > w->length - from ||
        from + length > w->capacity)
        return false;
    value_start(w);
    /* growing: the room first, so the source does not move under put */
    if (w->growing && room(w, length) == NULL) {
        w->length += length;
        return true;
    }
    put(w, w->buf + from, length);
    return true;
}

size_t jsonw_finish(jsonw *w)
{
    return w->failed || w->depth != 0 || w->after_key ? 0 : w->length;
}

char *jsonw_take(jsonw *w, size_t *length_out)
{
    size_t length = jsonw_finish(w);
    if (!w->growing || length == 0 || w->buf == NULL) {
        jsonw_discard(w);
        return NULL;
    }
    w->buf[length] = '\0'; /* capacity keeps one byte beyond */
    char *text = w->buf;
    w->buf = NULL;
    *length_out = length;
    return text;
}

void jsonw_discard(jsonw *w)
{
    if (w->growing)
        free(w->buf);
    w->buf = NULL;
    w->capacity = w->length = 0;
}
