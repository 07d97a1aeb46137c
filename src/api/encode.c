/* encode.c - JSON objects of clips, frames and errors. */
#include "api/encode.h"

#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "api/dtoa.h"
#include "core/fk.h"
#include "core/humanoid.h"
#include "core/rig.h"
#include "core/quat.h"
#include "core/sample.h"

json_t *api_vectors_new(const double *values, int count, int width)
{
    json_t *list = json_array();
    if (list == NULL)
        return NULL;
    for (int i = 0; i < count; i++) {
        json_t *item = json_array();
        if (item == NULL || json_array_append_new(list, item)) {
            json_decref(list);
            return NULL;
        }
        for (int k = 0; k < width; k++)
            if (json_array_append_new(item, json_real(values[i * width + k]))) {
                json_decref(list);
                return NULL;
            }
    }
    return list;
}

json_t *api_frame_new(const bvh_clip *clip, int frame, double time_s,
                      const double *positions, const double *orientations)
{
    return json_pack("{s:i, s:f, s:o, s:o}",
                     "frame", frame,
                     "time", time_s,
                     "positions", api_vectors_new(positions, clip->joint_count, 3),
                     "orientations", api_vectors_new(orientations, clip->joint_count, 4));
}

void api_frame_write(jsonw *w, const bvh_clip *clip, int frame, double time_s,
                     const double *positions, const double *orientations)
{
    jsonw_object_begin(w);
    jsonw_key(w, "frame");
    jsonw_int(w, frame);
    jsonw_key(w, "time");
    jsonw_real(w, time_s);
    jsonw_key(w, "positions");
    jsonw_array_begin(w);
    for (int j = 0; j < clip->joint_count; j++)
        jsonw_reals(w, positions + 3 * (size_t)j, 3);
    jsonw_array_end(w);
    jsonw_key(w, "orientations");
    jsonw_array_begin(w);
    for (int j = 0; j < clip->joint_count; j++)
        jsonw_reals(w, orientations + 4 * (size_t)j, 4);
    jsonw_array_end(w);
    jsonw_object_end(w);
}

static json_t *numbers_new(const double *values, int count)
{
    json_t *list = json_array();
    for (int i = 0; list && i < count; i++)
        if (json_array_append_new(list, json_real(values[i]))) {
            json_decref(list);
            return NULL;
        }
    return list;
}

json_t *api_ik_result_new(const ik_solution *s)
{
    const bvh_clip *clip = s->clip;
    json_t *names = json_array();
    for (int k = 0; names && k < s->chain_count; k++)
        json_array_append_new(names, json_string(clip->joints[s->chain[k]].name));
    return json_pack(
        "{s:s, s:b, s:f, s:f, s:i, s:o, s:f, s:o, s:s, s:[f,f,f], s:o, s:o, s:[f,f,f], s:o, "
        "s:s, s:o}",
        "solver", ik_solver_name(s->solver),
        "reached", s->reached,
        "error", s->error,
        "tolerance", s->tolerance,
        "iterations", s->iterations,
        "trace", numbers_new(s->trace, s->iterations),
        "elapsed_us", s->elapsed_us,
        "chain", names,
        "space", ik_space_name(s->space),
        "target", s->target[0], s->target[1], s->target[2],
        "frame", api_frame_new(clip, s->frame, s->time_s, s->positions, s->orientations),
        "rotations", api_vectors_new(s->rotations, clip->joint_count, 4),
        "root_position", s->root_position[0], s->root_position[1], s->root_position[2],
        "channels", numbers_new(s->channels, clip->channel_count),
        "limits", ik_limits_mode_name(s->limits),
        "pole", s->has_pole ? numbers_new(s->pole, 3) : json_null());
}

/* ---- IK results, with the texts of a starting pose ---------------------- */

api_pose_texts *api_pose_texts_new(const bvh_clip *clip, const double *local_rotations,
                                   const double *local_translations, int precision)
{
    size_t joints = (size_t)clip->joint_count;
    size_t count = joints * 11 + 3 + (size_t)clip->channel_count;
    size_t vectors = joints * 3 + 1;
    /* one block: the struct, values, ends, vector ends, then the texts */
    size_t head = sizeof(api_pose_texts) + count * (sizeof(double) + sizeof(unsigned)) +
                  vectors * sizeof(unsigned);
    char *block = malloc(head + count * (DTOA_BUFFER_SIZE + 1) + vectors * 3 +
                         count * DTOA_BUFFER_SIZE);
    if (block == NULL)
        return NULL;
    api_pose_texts *pose = (api_pose_texts *)block;
    double *values = (double *)(block + sizeof *pose);
    unsigned *ends = (unsigned *)(values + count);
    unsigned *vector_ends = ends + count;
    char *text = block + head;
    fk_pose(clip, local_rotations, local_translations, values, values + joints * 3);
    memcpy(values + joints * 7, local_rotations, joints * 4 * sizeof(double));
    memcpy(values + joints * 11, local_translations, 3 * sizeof(double));
    bvh_pose_to_channels(clip, local_rotations, local_translations, values + joints * 11 + 3);
    size_t at = 0;
    for (size_t i = 0; i < count; i++) {
        at += dtoa_json(values[i], precision, text + at);
        ends[i] = (unsigned)at;
        text[at++] = ',';
    }
    /* the vectors: 3-, 4-, 4-wide per joint, then the root's 3 */
    char *vector_text = text + at;
    size_t vat = 0, value = 0;
    for (size_t v = 0; v < vectors; v++) {
        size_t width = v < joints || v == vectors - 1 ? 3 : 4;
        unsigned from = value ? ends[value - 1] + 1 : 0;
        unsigned to = ends[value + width - 1];
        vector_text[vat++] = '[';
        memcpy(vector_text + vat, text + from, to - from);
        vat += to - from;
        vector_text[vat++] = ']';
        vector_ends[v] = (unsigned)vat;
        vector_text[vat++] = ',';
        value += width;
    }
    *pose = (api_pose_texts){.count = (int)count, .precision = precision, .values = values,
                             .ends = ends, .text = text, .vector_ends = vector_ends,
                             .vector_text = vector_text};
    /* the texts take far less than their room: give the rest back (in
     * place or moved: the pointers are rebased) */
    char *shrunk = realloc(block, head + at + vat);
    if (shrunk == NULL || shrunk == block)
        return pose;
    pose = (api_pose_texts *)shrunk;
    pose->values = (const double *)(shrunk + sizeof *pose);
    pose->ends = (const unsigned *)(pose->values + count);
    pose->vector_ends = pose->ends + count;
    pose->text = shrunk + head;
    pose->vector_text = pose->text + at;
    return pose;
}

/* `count` reals as one array, each from `pose` at index `first + i` when it
 * is the same double there (pose may be NULL). */
static void reals_from(jsonw *w, const double *values, size_t count, const api_pose_texts *pose,
                       size_t first)
{
    if (pose == NULL) {
        jsonw_reals(w, values, count);
        return;
    }
    unsigned start = first ? pose->ends[first - 1] + 1 : 0;
    jsonw_reals_known(w, values, count, pose->values + first, pose->text + start,
                      pose->ends + first, start);
}

/* doubles_same_bits of one vector, unrolled for POST /ik's widths (3 and 4). */
static inline bool same_vector(const double *a, const double *b, size_t width)
{
    if (width == 3)
        return doubles_same_bits(a, b, 3);
    if (width == 4)
        return doubles_same_bits(a, b, 4);
    return doubles_same_bits(a, b, width);
}

/* `count` width-vectors [[...],...] whose values start at index `first` of
 * the pose and whose vectors at vector `vector_first`: each run of vectors
 * that are all the pose's is one copy of their texts; the others are
 * written number by number (reals_from). */
static void vectors_from(jsonw *w, const double *values, int count, int width,
                         const api_pose_texts *pose, size_t first, size_t vector_first)
{
    jsonw_array_begin(w);
    size_t wide = (size_t)width;
    /* the text of the last vector written number by number: a vector of
     * the same bits right after it (an end site's orientation is its
     * parent's) is a copy of it */
    int last = -1;
    size_t last_from = 0, last_length = 0;
    for (int j = 0; j < count;) {
        int k = j;
        if (pose && memcmp(values + wide * (size_t)j, pose->values + first + wide * (size_t)j,
                           wide * (size_t)(count - j) * sizeof *values) == 0)
            k = count; /* all the rest are the pose's (a solve moves one chain) */
        while (pose && k < count &&
               same_vector(values + wide * (size_t)k, pose->values + first + wide * (size_t)k,
                           wide))
            k++;
        if (k > j) {
            size_t v = vector_first + (size_t)j;
            unsigned from = v ? pose->vector_ends[v - 1] + 1 : 0;
            unsigned to = pose->vector_ends[vector_first + (size_t)k - 1];
            jsonw_raw(w, pose->vector_text + from, to - from);
            j = k;
        } else {
            const double *v = values + wide * (size_t)j;
            if (!(j > 0 && last == j - 1 && same_vector(v, v - wide, wide) &&
                  jsonw_repeat(w, last_from, last_length))) {
                size_t before = w->length + (j > 0); /* after the comma */
                reals_from(w, v, wide, pose, first + wide * (size_t)j);
                last = j;
                last_from = before;
                last_length = w->length - before;
            } else {
                last = j;
            }
            j++;
        }
    }
    jsonw_array_end(w);
}

void api_ik_result_write_pose(jsonw *w, const ik_solution *s, const char *clip_id,
                              const api_pose_texts *pose)
{
    const bvh_clip *clip = s->clip;
    size_t joints = (size_t)clip->joint_count;
    if (pose && (pose->precision != w->precision ||
                 (size_t)pose->count != joints * 11 + 3 + (size_t)clip->channel_count))
        pose = NULL;
    jsonw_object_begin(w);
    JSONW_KEY(w, "solver");
    jsonw_string(w, ik_solver_name(s->solver));
    JSONW_KEY(w, "reached");
    jsonw_bool(w, s->reached);
    JSONW_KEY(w, "error");
    jsonw_real(w, s->error);
    JSONW_KEY(w, "tolerance");
    jsonw_real(w, s->tolerance);
    JSONW_KEY(w, "iterations");
    jsonw_int(w, s->iterations);
    JSONW_KEY(w, "trace");
    jsonw_reals(w, s->trace, (size_t)(s->iterations > 0 ? s->iterations : 0));
    JSONW_KEY(w, "elapsed_us");
    jsonw_real(w, s->elapsed_us);
    JSONW_KEY(w, "chain");
    jsonw_array_begin(w);
    for (int k = 0; k < s->chain_count; k++)
        jsonw_string(w, clip->joints[s->chain[k]].name);
    jsonw_array_end(w);
    JSONW_KEY(w, "space");
    jsonw_string(w, ik_space_name(s->space));
    JSONW_KEY(w, "target");
    jsonw_reals(w, s->target, 3);
    JSONW_KEY(w, "frame");
    /* the FRAME object, as api_frame_write writes it */
    jsonw_object_begin(w);
    JSONW_KEY(w, "frame");
    jsonw_int(w, s->frame);
    JSONW_KEY(w, "time");
    jsonw_real(w, s->time_s);
    JSONW_KEY(w, "positions");
    vectors_from(w, s->positions, clip->joint_count, 3, pose, 0, 0);
    JSONW_KEY(w, "orientations");
    vectors_from(w, s->orientations, clip->joint_count, 4, pose, joints * 3, joints);
    jsonw_object_end(w);
    JSONW_KEY(w, "rotations");
    vectors_from(w, s->rotations, clip->joint_count, 4, pose, joints * 7, joints * 2);
    JSONW_KEY(w, "root_position");
    reals_from(w, s->root_position, 3, pose, joints * 11);
    JSONW_KEY(w, "channels");
    reals_from(w, s->channels, (size_t)clip->channel_count, pose, joints * 11 + 3);
    JSONW_KEY(w, "limits");
    jsonw_string(w, ik_limits_mode_name(s->limits));
    JSONW_KEY(w, "pole");
    if (s->has_pole)
        jsonw_reals(w, s->pole, 3);
    else
        jsonw_null(w);
    if (clip_id) {
        JSONW_KEY(w, "clip");
        jsonw_string(w, clip_id);
    }
    jsonw_object_end(w);
}

void api_ik_result_write(jsonw *w, const ik_solution *s, const char *clip_id)
{
    api_ik_result_write_pose(w, s, clip_id, NULL);
}

static json_t *joint_new(const bvh_joint *joint)
{
    json_t *channels = json_array();
    for (int c = 0; channels && c < joint->channel_count; c++)
        json_array_append_new(channels,
                              json_string(bvh_channel_name((bvh_channel)joint->channels[c])));
    return json_pack("{s:s, s:i, s:[f,f,f], s:o, s:b}",
                     "name", joint->name,
                     "parent", joint->parent,
                     "offset", joint->offset[0], joint->offset[1], joint->offset[2],
                     "channels", channels,
                     "end_site", joint->end_site);
}

json_t *api_info_new(const bvh_clip *clip, const char *name)
{
    json_t *warnings = json_array();
    for (int i = 0; warnings && i < clip->warning_count; i++)
        json_array_append_new(warnings, json_string(clip->warnings[i]));
    json_t *joints = json_array();
    for (int j = 0; joints && j < clip->joint_count; j++)
        if (json_array_append_new(joints, joint_new(&clip->joints[j]))) {
            json_decref(joints);
            joints = NULL;
        }
    humanoid_map map;
    bool mapped = humanoid_map_build(clip, NULL, 0, &map, NULL) == 0;
    json_t *humanoid = mapped ? api_humanoid_new(clip, &map) : json_null();
    int body = rig_body_root(clip, mapped ? &map : NULL);
    return json_pack("{s:s, s:i, s:f, s:f, s:f, s:f, s:o, s:o, s:o, s:s}",
                     "name", name,
                     "frames", clip->frame_count,
                     "frame_time", clip->frame_time_s,
                     "fps", 1.0 / clip->frame_time_s,
                     "duration", sample_duration(clip),
                     "height", bvh_clip_height(clip),
                     "warnings", warnings,
                     "joints", joints,
                     "humanoid", humanoid,
                     "body", clip->joints[body].name);
}

json_t *api_humanoid_new(const bvh_clip *clip, const humanoid_map *map)
{
    json_t *bones = json_object();
    json_t *required = json_array();
    json_t *optional = json_array();
    if (bones == NULL || required == NULL || optional == NULL)
        goto fail;
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++) {
        const humanoid_bone_info *info = humanoid_bone_get(b);
        int joint = map->joint[b];
        if (joint < 0) {
            if (json_array_append_new(info->required ? required : optional,
                                      json_string(info->name)))
                goto fail;
            continue;
        }
        json_t *entry = json_pack("{s:s, s:s}", "joint", clip->joints[joint].name,
                                  "why", humanoid_why_name(map->why[b]));
        if (json_object_set_new(bones, info->name, entry))
            goto fail;
    }
    return json_pack("{s:b, s:o, s:{s:o, s:o}}", "humanoid", map->humanoid, "bones", bones,
                     "missing", "required", required, "optional", optional);
fail:
    json_decref(bones);
    json_decref(required);
    json_decref(optional);
    return NULL;
}

json_t *api_fk_document_new(const bvh_clip *clip, const char *name)
{
    json_t *names = json_array();
    json_t *parents = json_array();
    for (int j = 0; names && parents && j < clip->joint_count; j++) {
        json_array_append_new(names, json_string(clip->joints[j].name));
        json_array_append_new(parents, json_integer(clip->joints[j].parent));
    }
    return json_pack("{s:s, s:o, s:o, s:[]}", "name", name, "joints", names,
                     "parents", parents, "frames");
}

json_t *api_error_new(const char *code, const char *message, int line)
{
    json_t *error = json_pack("{s:s, s:s}", "code", code, "message", message);
    if (error && line > 0)
        json_object_set_new(error, "line", json_integer(line));
    return json_pack("{s:o}", "error", error);
}
