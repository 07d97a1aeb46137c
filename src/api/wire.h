/* wire.h - every output format of bvhd, written into caller buffers.
 *
 * One place for the bytes bvhd puts on the wire: the FRAME JSON object, the
 * stream's JSON frame message, the HTTP binary frames ("BVHF"), the
 * stream's binary frame ("BVHS", versions 1 and 2), the raw float32
 * dump of `bvhd fk --format f32`, and the header of a WebSocket frame the
 * stream writes without libwebsockets' lws_write (server/stream.c). docs/API.md and docs/STREAM.md describe
 * them for clients.
 *
 * Every writer follows one contract, like snprintf without the NUL:
 *
 *     size_t wire_X(..., buf, capacity)
 *
 * returns the number of bytes the complete output needs, and writes it to
 * buf only when that is <= capacity; 0 means failure (bad arguments, or out
 * of memory). buf may be NULL when
 * capacity is 0, which measures. Nothing is ever written at or past
 * buf + capacity. When the output does not fit, the binary writers leave
 * buf untouched; the JSON writers may leave a partial text in
 * buf[0, capacity) (the streaming writer writes as it goes), so the caller
 * must not use buf then. Text outputs are not NUL-terminated.
 *
 * The binary writers do not allocate. All numbers are little-endian;
 * positions and orientations are rounded to float32. Positions are GLOBAL,
 * in clip units; orientations are GLOBAL unit quaternions [x, y, z, w].
 */
#ifndef BVHD_API_WIRE_H
#define BVHD_API_WIRE_H

#include <stdbool.h>
#include <stddef.h>

#include "core/bvh.h"

/* One pose as the FRAME object carries it. */
typedef struct wire_pose {
    const bvh_clip *clip;        /* the skeleton: clip->joint_count joints */
    int frame;                   /* frame number; -1 for the rest pose */
    double time_s;               /* the FRAME's "time", clip seconds (0 for rest) */
    const double *positions;     /* joint_count × 3, global */
    const double *orientations;  /* joint_count × 4, global [x, y, z, w] */
} wire_pose;

/* The head fields of a stream frame message (JSON and binary). */
typedef struct wire_stream_head {
    const char *clip_id;         /* "clip" (JSON only) */
    double t;                    /* "t", the schedule's clip time in seconds */
    bool live;                   /* JSON: "live":true is present (live channel) */
    bool ik;                     /* IK was applied: JSON "ik" object, binary flag bit 0 */
    bool ik_reached;             /* JSON "ik.reached", binary flag bit 1 */
    double ik_error;             /* distance end joint → target, clip units */
    int ik_iterations;           /* iterations run */
    const double *ik_trace;      /* NULL, or the error after each of the ik_iterations: JSON
                                    "ik.trace", binary trailer (see wire_bvhs) */
} wire_stream_head;

/* ---- JSON ----------------------------------------------------------------- */

/* FRAME = {"frame":N,"time":T,"positions":[[x,y,z]...],
 * "orientations":[[x,y,z,w]...]}, compact, numbers with `precision`
 * significant digits (1..31; 0 means jansson's default of 17): exactly
 * the bytes of json_dumps(api_frame_new(...), JSON_COMPACT |
 * JSON_REAL_PRECISION(precision)), written by api/jsonw.h with the
 * correctly rounded formatter of api/dtoa.h (no jansson, no printf on the
 * common path). A non-finite number, which jansson refuses, is written as
 * null. */
size_t wire_frame_json(const wire_pose *pose, int precision, char *buf, size_t capacity);

/* The stream's JSON frame message
 *   {"type":"frame","clip":ID,"t":T[,"live":true]
 *    [,"ik":{"reached":B,"error":E,"iterations":N[,"trace":[E1..EN]]}], + the FRAME fields}
 * where the FRAME fields come from `frame_json` (frame_json_length bytes of
 * an already encoded FRAME object, e.g. store_frame_json's) when it is not
 * NULL, else from `pose` encoded as wire_frame_json does. The head is
 * written the same way, with the same `precision`. Returns 0 as well when
 * frame_json is not a JSON object text or both sources are NULL. */
size_t wire_stream_json(const wire_stream_head *head, const char *frame_json,
                        size_t frame_json_length, const wire_pose *pose, int precision,
                        char *buf, size_t capacity);

/* {"frames":[FRAME,...]}: the FRAME objects of `count` already encoded
 * texts (each a JSON object, e.g. store_frame_json's), in order. */
size_t wire_frames_json(const char *const *frames, const size_t *lengths, size_t count,
                        char *buf, size_t capacity);

/* ---- binary ------------------------------------------------------------- */

enum {
    WIRE_HEADER_BYTES = 32,      /* BVHF and BVHS headers */
    WIRE_BVHS_VERSION_DEFAULT = 2
};

/* Raw float32 of `count` doubles, nothing else: 4 × count bytes (the
 * output of `bvhd fk --format f32` is this of frames × joints × 3
 * positions). */
size_t wire_f32_size(size_t count);
size_t wire_f32(const double *values, size_t count, unsigned char *buf, size_t capacity);

/* BVHF, the HTTP binary frames body (GET /clips/{id}/frames with Accept:
 * application/octet-stream): "BVHF", u32 version 1, u32 frames (count),
 * u32 joints, u32 first (from), u32 step, f32 frame_time, u32 reserved 0;
 * then f32 positions count × joints × 3. `positions` holds the whole clip
 * (frame_count × joint_count × 3, frame-major); frame from + k × step is
 * the k-th in the body. Returns 0 unless from >= 0, step >= 1, count >= 0
 * and, when count > 0, every frame is inside the clip. */
size_t wire_bvhf_size(size_t count, size_t joints);
size_t wire_bvhf(const bvh_clip *clip, const double *positions, int from, int step, int count,
                 unsigned char *buf, size_t capacity);

/* BVHS, the stream's binary frame: "BVHS", u32 version, u32 frame
 * (pose->frame), u32 joints, f64 t (head->t), u32 flags (bit 0 IK applied,
 * bit 1 reached) | min(iterations, 0xffff) << 16, f32 IK error (0 without
 * IK); then f32 positions joints × 3 and, in version 2 only, f32
 * orientations joints × 4. `version` is 1 or 2 (WIRE_BVHS_VERSION_DEFAULT);
 * returns 0 for any other, or for version 2 without orientations.
 * With IK applied and head->ik_trace set, f32 × min(iterations, 0xffff)
 * trace values follow (wire_bvhs_size is the size without them).
 * pose->time_s is not used (the stream carries head->t). */
size_t wire_bvhs_size(int version, size_t joints);
size_t wire_bvhs(int version, const wire_stream_head *head, const wire_pose *pose,
                 unsigned char *buf, size_t capacity);

/* The header of one unfragmented, unmasked WebSocket frame from a server
 * (RFC 6455, section 5.2) carrying `payload_length` bytes of a text
 * message, or of a binary one when `binary`: FIN and the opcode (0x1 text,
 * 0x2 binary), then the length in the fewest bytes the RFC allows (7 bits;
 * 126 and 16 bits big-endian; 127 and 64 bits big-endian). 2, 4 or 10
 * bytes; the message's bytes follow it. */
size_t wire_ws_header(size_t payload_length, bool binary, unsigned char *buf, size_t capacity);

#endif
