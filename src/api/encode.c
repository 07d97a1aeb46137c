/* encode.c - JSON objects of clips, frames and errors. */
#include "api/encode.h"

#include "core/humanoid.h"
#include "core/rig.h"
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

void api_ik_result_write(jsonw *w, const ik_solution *s, const char *clip_id)
{
    const bvh_clip *clip = s->clip;
    jsonw_object_begin(w);
    jsonw_key(w, "solver");
    jsonw_string(w, ik_solver_name(s->solver));
    jsonw_key(w, "reached");
    jsonw_bool(w, s->reached);
    jsonw_key(w, "error");
    jsonw_real(w, s->error);
    jsonw_key(w, "tolerance");
    jsonw_real(w, s->tolerance);
    jsonw_key(w, "iterations");
    jsonw_int(w, s->iterations);
    jsonw_key(w, "trace");
    jsonw_reals(w, s->trace, (size_t)(s->iterations > 0 ? s->iterations : 0));
    jsonw_key(w, "elapsed_us");
    jsonw_real(w, s->elapsed_us);
    jsonw_key(w, "chain");
    jsonw_array_begin(w);
    for (int k = 0; k < s->chain_count; k++)
        jsonw_string(w, clip->joints[s->chain[k]].name);
    jsonw_array_end(w);
    jsonw_key(w, "space");
    jsonw_string(w, ik_space_name(s->space));
    jsonw_key(w, "target");
    jsonw_reals(w, s->target, 3);
    jsonw_key(w, "frame");
    api_frame_write(w, clip, s->frame, s->time_s, s->positions, s->orientations);
    jsonw_key(w, "rotations");
    jsonw_array_begin(w);
    for (int j = 0; j < clip->joint_count; j++)
        jsonw_reals(w, s->rotations + 4 * (size_t)j, 4);
    jsonw_array_end(w);
    jsonw_key(w, "root_position");
    jsonw_reals(w, s->root_position, 3);
    jsonw_key(w, "channels");
    jsonw_reals(w, s->channels, (size_t)clip->channel_count);
    jsonw_key(w, "limits");
    jsonw_string(w, ik_limits_mode_name(s->limits));
    jsonw_key(w, "pole");
    if (s->has_pole)
        jsonw_reals(w, s->pole, 3);
    else
        jsonw_null(w);
    if (clip_id) {
        jsonw_key(w, "clip");
        jsonw_string(w, clip_id);
    }
    jsonw_object_end(w);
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
