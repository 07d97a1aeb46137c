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
