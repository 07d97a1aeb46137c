/* request.h - the one decoder of every request: HTTP query strings, HTTP
 * bodies and stream messages, into plain C structs.
 *
 * Handlers never see a json_t or a query string: they get one of the
 * structs below, already checked for types and domains. Every decoder is
 * strict: a field (or query parameter) it does not know is refused. Errors
 * are API_E_BAD_ARGUMENT (or API_E_BAD_JSON, with line and column) whose
 * message starts with a JSON path, for example
 *   "$.limits[0].max_angle: must be a positive number of degrees"
 *   "?step: must be a whole number >= 1".
 * Checks that need the clip (a frame past its end, an unknown joint) are
 * made later, by the handler or the solver, against the clip it resolved.
 */
#ifndef BVHD_API_REQUEST_H
#define BVHD_API_REQUEST_H

#include <stdbool.h>
#include <stddef.h>

#include "api/errors.h"
#include "api/ik_run.h"

enum { API_ID_MAX = 128 };

/* ---- HTTP query strings -------------------------------------------------- */

/* A query string as the HTTP glue decoded it: (name, value) pairs; a value
 * is NULL for a bare `?name`. */
typedef struct {
    const char *name;
    const char *value;
} api_param;

typedef struct {
    const api_param *params;
    int count;
} api_query;

/* GET /clips/{id}/frames?from&to&step: the frames from, from + step, ...
 * below to. Absent fields: from 0, to the frame count (to = -1 here),
 * step 1. */
typedef struct {
    long long from, to, step;
} frames_request;

int api_decode_frames(const api_query *query, frames_request *out, api_error *err);

/* GET /clips/{id}/pose?t&loop */
typedef struct {
    double t;
    bool loop;
} pose_request;

int api_decode_pose(const api_query *query, pose_request *out, api_error *err);

/* Routes that take no parameters: any parameter is refused. */
int api_decode_no_params(const api_query *query, api_error *err);

/* ---- POST /ik -------------------------------------------------------------- */

/* {"clip", "frame" | "t" [+ "loop"] | "rest" | "channels", "start", "end",
 *  "target", "space", "solver", "iterations", "tolerance", "damping",
 *  "pole", "limits"} */
typedef struct {
    char clip[API_ID_MAX + 1];
    ik_request ik;           /* ik.channels points at `channels` */
    double *channels;        /* owned; channel_count values */
    int channel_count;
} ik_http_request;

/* Decode a POST /ik body. On success the caller owns out->channels: free
 * it with api_ik_http_request_fini(). */
int api_decode_ik(const char *body, size_t length, ik_http_request *out, api_error *err);
void api_ik_http_request_fini(ik_http_request *request);

/* ---- POST /clips/{id}/retarget ------------------------------------------------ */

/* {"onto": the target clip's id, "id": the new clip's id}; both required. */
typedef struct {
    char onto[API_ID_MAX + 1];
    char id[API_ID_MAX + 1];
} retarget_request;

int api_decode_retarget(const char *body, size_t length, retarget_request *out, api_error *err);

/* ---- stream messages -------------------------------------------------------- */

typedef enum {
    MSG_SUBSCRIBE = 0,
    MSG_IK,
    MSG_IK_CLEAR,
    MSG_PAUSE,
    MSG_RESUME,
    MSG_SEEK,
    MSG_SPEED,
    MSG_PING,
    MSG_VMC,
    MSG_TYPE_COUNT
} api_message_type;

/* {"type":"subscribe","clip","fps","speed","from","loop","live","format",
 *  "binary_version"} */
typedef struct {
    char clip[API_ID_MAX + 1];
    bool has_fps;
    double fps;              /* 0.1 .. 240; default: the clip's own */
    double speed;            /* [-16, 16], default 1 */
    double from;             /* clip seconds, default 0 */
    bool loop;               /* default true */
    bool live;               /* default false */
    bool binary;             /* "format": "binary" */
    int binary_version;      /* 1 or 2 (default) */
} subscribe_request;

/* {"type":"seek","t"} or {"type":"seek","frame"} */
typedef struct {
    bool by_frame;
    long long frame;
    double t;
} seek_request;

/* {"type":"vmc","to":"HOST:PORT" | null, "metres_per_unit"}: mirror the
 * subscription to a VMC receiver (docs/VMC.md), or stop (null). "to" is
 * required; the allowlist is the session's to check. */
enum { API_VMC_TARGET_MAX = 255 };
typedef struct {
    bool stop;                             /* "to": null */
    char to[API_VMC_TARGET_MAX + 1];
    double metres_per_unit;                /* (0, 1000]; 0 when absent: 1.7 m tall */
} vmc_request;

typedef struct {
    api_message_type type;
    union {
        vmc_request vmc;
        subscribe_request subscribe;
        ik_goal ik;                  /* {"type":"ik", the IK fields of POST /ik} */
        seek_request seek;
        double speed;                /* {"type":"speed","value"} */
    } as;
} api_message;

/* Decode one stream message (a JSON object with a string "type"). */
int api_decode_message(const char *text, size_t length, api_message *out, api_error *err);

/* Name of a message type ("subscribe", ...). */
const char *api_message_type_name(api_message_type type);

#endif
