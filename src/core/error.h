/* error.h - the one error convention of bvhd.
 *
 * Every fallible function returns 0 (BVHD_OK) or a negative bvhd_code and,
 * when the caller passes one, fills a bvhd_error. The first error wins: a
 * function never overwrites an error struct whose code is already set, so
 * the innermost, most precise message reaches the user.
 *
 * One table (error.c) maps each code to a stable name (used as the "code"
 * field of JSON errors) and to the HTTP status a server answers with.
 */
#ifndef BVHD_CORE_ERROR_H
#define BVHD_CORE_ERROR_H

typedef enum {
    BVHD_OK = 0,
    BVHD_E_SYNTAX = -1,     /* malformed input text (BVH, numbers) */
    BVHD_E_LIMIT = -2,      /* input past a configured limit */
    BVHD_E_NOMEM = -3,      /* allocation failed */
    BVHD_E_ARGUMENT = -4,   /* a parameter out of its domain (non-finite, negative) */
    BVHD_E_RANGE = -5,      /* an index past the end (frame number) */
    BVHD_E_NOT_FOUND = -6,  /* a named thing does not exist (joint, clip) */
    BVHD_E_IO = -7,         /* reading or writing a file failed (CLI/server only) */
    BVHD_E_INTERNAL = -8    /* a bug: should never reach a user */
} bvhd_code;

enum { BVHD_ERROR_MESSAGE_MAX = 256 };

typedef struct {
    int code;      /* bvhd_code; 0 while no error has been recorded */
    int line;      /* 1-based line of the input, 0 when not about a text */
    int column;    /* 1-based column, 0 when unknown */
    char message[BVHD_ERROR_MESSAGE_MAX];
} bvhd_error;

/* Record an error in err (if err is non-NULL and holds no error yet) and
 * return code, so callers can write `return bvhd_error_set(err, ...)`. */
int bvhd_error_set(bvhd_error *err, int code, int line, int column,
                   const char *format, ...)
    __attribute__((format(printf, 5, 6)));

/* Stable lower-case name of a code ("syntax", "limit", ...); "unknown" for
 * a value that is not a bvhd_code. */
const char *bvhd_code_name(int code);

/* HTTP status a server answers with when a request fails with this code. */
int bvhd_code_http_status(int code);

#endif
