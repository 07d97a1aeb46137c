/* errors.h - the one table of wire outcomes: code, HTTP status, meaning.
 *
 * Every answer bvhd gives over HTTP or the stream is one row of this
 * table. Handlers return an api_code and never an HTTP status number; the
 * HTTP glue asks api_code_status() for it, the stream sends the name. The
 * success rows come first; every row from API_E_BAD_ARGUMENT on is an error
 * whose name is the "code" field of {"error":{"code","message"}} (HTTP) or
 * {"type":"error","code","message"} (stream). docs/API.md's error table is
 * checked against this table by tests/api/test_errors.c.
 *
 * The kinematics core keeps its own bvhd_code (core/error.h);
 * api_code_from_core() maps it onto a row here.
 */
#ifndef BVHD_API_ERRORS_H
#define BVHD_API_ERRORS_H

#include <stdarg.h>

#include "core/error.h"

/* X(enum, name, HTTP status, one-line meaning) */
#define API_CODES(X)                                                                              \
    X(API_OK, "ok", 200, "the request succeeded")                                               \
    X(API_CREATED, "created", 201, "a clip was stored")                                         \
    X(API_NO_CONTENT, "no_content", 204, "a clip was deleted; an OPTIONS answer")               \
    X(API_NOT_MODIFIED, "not_modified", 304, "If-None-Match names the current ETag")            \
    X(API_E_BAD_ARGUMENT, "bad_argument", 400,                                                  \
      "a bad query parameter, field, value or id; an unknown field")                             \
    X(API_E_BAD_JSON, "bad_json", 400, "a body or message that is not valid JSON")              \
    X(API_E_UNAUTHORIZED, "unauthorized", 401,                                                  \
      "PUT or DELETE without the admin bearer token (with WWW-Authenticate: Bearer)")           \
    X(API_E_FORBIDDEN, "forbidden", 403,                                                         \
      "PUT or DELETE while no admin_token is configured; a stream `vmc` destination not in vmc_targets") \
    X(API_E_NOT_FOUND, "not_found", 404, "no such clip, joint, route or file; a frame URL past the clip's end")           \
    X(API_E_OUT_OF_RANGE, "out_of_range", 404, "a frame number in a request body past the clip's end")             \
    X(API_E_METHOD, "method_not_allowed", 405, "a method the route does not take (with Allow)") \
    X(API_E_CLIP_DELETED, "clip_deleted", 410, "the streamed clip was deleted (stream only)")    \
    X(API_E_TOO_LARGE, "too_large", 413, "a body over the route's byte limit")                  \
    X(API_E_MEDIA_TYPE, "unsupported_media_type", 415,                                          \
      "a JSON route without Content-Type: application/json")                                    \
    X(API_E_SYNTAX, "syntax", 422, "an uploaded BVH that does not parse (with line)")           \
    X(API_E_LIMIT, "limit", 422,                                                                \
      "over a configured limit: max_joints, max_depth, max_frames_per_request")                 \
    X(API_E_IO, "io", 500, "a clip could not be written to or removed from clips_dir")          \
    X(API_E_INTERNAL, "internal", 500, "a bug: should never reach a user")                      \
    X(API_E_NO_MEMORY, "no_memory", 503, "out of memory")                                       \
    X(API_E_NO_SPACE, "insufficient_storage", 507,                                              \
      "clips_dir's file system is full, or a file size limit was reached; the old clip stays")

typedef enum {
#define API_CODE_ENUM(id, name, status, meaning) id,
    API_CODES(API_CODE_ENUM)
#undef API_CODE_ENUM
    API_CODE_COUNT
} api_code;

/* The first error code: rows before it are successes. */
#define API_FIRST_ERROR API_E_BAD_ARGUMENT

/* Name, HTTP status and meaning of a code; an out-of-range value reads as
 * API_E_INTERNAL. */
const char *api_code_name(api_code code);
int api_code_status(api_code code);
const char *api_code_meaning(api_code code);

/* The row of a core bvhd_code (BVHD_E_RANGE → out_of_range, ...). */
api_code api_code_from_core(int bvhd_code);

enum { API_ERROR_MESSAGE_MAX = 400 };

/* An error on its way to the wire. `line` and `column` locate it in the
 * text of a body (JSON or BVH) when > 0. */
typedef struct {
    api_code code;          /* API_OK while no error has been recorded */
    int line, column;
    char message[API_ERROR_MESSAGE_MAX];
} api_error;

/* Record an error in err (when err holds none yet: the first error wins)
 * and return its code, so callers can write `return api_fail(err, ...)`.
 * The message is scrubbed to printable ASCII, since it may quote input. */
api_code api_fail(api_error *err, api_code code, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
api_code api_vfail(api_error *err, api_code code, const char *format, va_list args);

/* The same for a core error (its code mapped, its line kept). */
api_code api_fail_core(api_error *err, const bvhd_error *core);

/* Replace every byte outside printable ASCII with '?', in place: texts
 * that quote user input stay valid UTF-8 for jansson and the log. */
void api_scrub(char *text);

#endif
