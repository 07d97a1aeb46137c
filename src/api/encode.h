/* encode.h - the one JSON encoder of bvhd's objects (jansson).
 *
 * The CLI, the HTTP server and the WebSocket stream all print these same
 * objects, so they are built in one place. Every function returns a NEW
 * reference (caller json_decref()s it) or NULL when out of memory.
 *
 * FRAME = {"frame": N, "time": T, "positions": [[x,y,z]...],
 *          "orientations": [[x,y,z,w]...]}
 * in joint order, GLOBAL positions in clip units, orientations as unit
 * quaternions [x, y, z, w].
 */
#ifndef BVHD_API_ENCODE_H
#define BVHD_API_ENCODE_H

#include <jansson.h>

#include "api/ik_run.h"
#include "api/jsonw.h"
#include "core/bvh.h"
#include "core/humanoid.h"

/* Flags for json_dump*: compact, 12 significant digits per number. */
#define API_JSON_FLAGS (JSON_COMPACT | JSON_REAL_PRECISION(12))

/* {"name","frames","frame_time","fps","duration","height","warnings",
 *  "joints":[{"name","parent","offset","channels","end_site"}],
 *  "humanoid": api_humanoid_new of the clip's map without overrides} */
json_t *api_info_new(const bvh_clip *clip, const char *name);

/* The humanoid map (core/humanoid.h) as
 * {"humanoid": bool (every required bone mapped),
 *  "bones": {"<VRM bone name>": {"joint": "<joint name>",
 *                                "why": "name"|"structure"|"override"}, ...},
 *  "missing": {"required": [bone names], "optional": [bone names]}},
 * bones in the VRM 1.0 table's order. */
json_t *api_humanoid_new(const bvh_clip *clip, const humanoid_map *map);

/* One FRAME object from global positions and orientations. */
json_t *api_frame_new(const bvh_clip *clip, int frame, double time_s,
                      const double *positions, const double *orientations);

/* The same FRAME object written straight to text by a streaming writer
 * (the hot path: cached frames, streams, IK results); the bytes are
 * json_dumps's of api_frame_new's object at the writer's precision. */
void api_frame_write(jsonw *w, const bvh_clip *clip, int frame, double time_s,
                     const double *positions, const double *orientations);

/* The IK result object of a solution (api/ik_run.h lists its fields). */
json_t *api_ik_result_new(const ik_solution *solution);

/* The same object written by a streaming writer, with "clip": clip_id
 * appended when clip_id is not NULL (what POST /ik answers). */
void api_ik_result_write(jsonw *w, const ik_solution *solution, const char *clip_id);

/* The numbers of one pose of a clip, as IK results print them, and their
 * texts at one precision: a solve changes only the joints its chain moves,
 * so most numbers of a result from this pose are these, bit for bit, and
 * their text is copied instead of formatted. `values` holds, in result
 * order: positions (joint_count × 3, global), orientations (× 4, global),
 * rotations (× 4, local), root_position (3), channels (channel_count): the
 * result of a solve that moves nothing. Immutable once built. */
typedef struct api_pose_texts {
    int count;
    int precision;            /* of the texts, as jsonw's */
    const double *values;     /* count */
    const unsigned *ends;     /* text of value i: text[i ? ends[i-1] + 1 : 0, ends[i]) */
    const char *text;         /* the texts, one ',' between two (jsonw_reals_known's) */
    /* the same texts as vectors: positions, orientations, rotations (joint_count
     * each), root_position; vector v is vector_text[v ? vector_ends[v-1] + 1 : 0,
     * vector_ends[v]), "[a,b,c]", one ',' between two */
    const unsigned *vector_ends;
    const char *vector_text;
} api_pose_texts;

/* The pose texts of the local pose (rotations, translations) of `clip` at
 * `precision`: FK, channel row and texts computed now. One block: free()
 * it. NULL when out of memory. */
api_pose_texts *api_pose_texts_new(const bvh_clip *clip, const double *local_rotations,
                                   const double *local_translations, int precision);

/* api_ik_result_write, taking each number's text from `pose` (may be NULL)
 * when the number is bit for bit the one at its place there and the
 * precisions agree: the same bytes, fewer numbers formatted. */
void api_ik_result_write_pose(jsonw *w, const ik_solution *solution, const char *clip_id,
                              const api_pose_texts *pose);

/* {"name","joints":[names],"parents":[...],"frames":[]}: the frame list
 * is empty, for the caller to append FRAME objects to. */
json_t *api_fk_document_new(const bvh_clip *clip, const char *name);

/* [[x,y,z] ...] of `count` 3-vectors, or of 4-vectors with width 4. */
json_t *api_vectors_new(const double *values, int count, int width);

/* {"error":{"code","message"}} plus "line" when line > 0. */
json_t *api_error_new(const char *code, const char *message, int line);

#endif
