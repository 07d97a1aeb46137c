/* gltf.c - the glTF 2.0 writer: buffer layout → binary data → JSON → container.
 *
 * The JSON is built with jansson and dumped once; the binary data is one
 * buffer the writer lays out itself (all float32, so every view and
 * accessor is 4-byte aligned without padding).
 */
#include "api/gltf.h"

#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "api/le_bytes.h"
#include "api/version.h"
#include "core/fk.h"
#include "core/quat.h"

enum {
    GL_FLOAT = 5126,
    GLB_MAGIC = 0x46546C67,      /* "glTF" */
    GLB_VERSION = 2,
    GLB_CHUNK_JSON = 0x4E4F534A, /* "JSON" */
    GLB_CHUNK_BIN = 0x004E4942   /* "BIN\0" */
};

double gltf_guess_metres_per_unit(const bvh_clip *clip)
{
    return bvh_clip_height(clip) > 10.0 ? 0.01 : 1.0;
}

/* ======================================================================
 * the buffer's layout
 * ====================================================================== */

/* Where each block of the binary buffer lies; sizes in bytes. */
typedef struct {
    int joint_count, frame_count;
    int rotated;          /* joints with a rotation channel: not End Sites */
    int translated;       /* joints with position channels */
    size_t times_offset, times_bytes;
    size_t ibm_offset, ibm_bytes;
    size_t rotations_offset, rotations_bytes;   /* rotated × frames × 16 */
    size_t translations_offset, translations_bytes; /* translated × frames × 12 */
    size_t total;
} layout;

static bool has_position_channel(const bvh_joint *joint)
{
    for (int c = 0; c < joint->channel_count; c++)
        if (joint->channels[c] < 3)
            return true;
    return false;
}

/* a · b into *out, false on overflow */
static bool mul_size(size_t a, size_t b, size_t *out)
{
    if (a != 0 && b > SIZE_MAX / a)
        return false;
    *out = a * b;
    return true;
}

static int plan(const bvh_clip *clip, layout *l, bvhd_error *err)
{
    memset(l, 0, sizeof *l);
    l->joint_count = clip->joint_count;
    l->frame_count = clip->frame_count;
    for (int j = 0; j < clip->joint_count; j++) {
        l->rotated += !clip->joints[j].end_site;
        l->translated += has_position_channel(&clip->joints[j]);
    }
    size_t frames = (size_t)clip->frame_count, per_rotation, per_translation;
    bool ok = mul_size(frames, 4, &l->times_bytes) &&
              mul_size((size_t)clip->joint_count, 64, &l->ibm_bytes) &&
              mul_size(frames, 16, &per_rotation) &&
              mul_size(per_rotation, (size_t)l->rotated, &l->rotations_bytes) &&
              mul_size(frames, 12, &per_translation) &&
              mul_size(per_translation, (size_t)l->translated, &l->translations_bytes);
    /* the whole asset must fit GLB's 32-bit length, with room for the JSON */
    const size_t cap = (size_t)UINT32_MAX / 2;
    if (!ok || l->times_bytes > cap || l->ibm_bytes > cap || l->rotations_bytes > cap ||
        l->translations_bytes > cap ||
        l->times_bytes + l->ibm_bytes + l->rotations_bytes + l->translations_bytes > cap)
        return bvhd_error_set(err, BVHD_E_LIMIT, 0, 0,
                              "the clip's animation would pass glTF's 4 GiB limit");
    l->times_offset = 0;
    l->ibm_offset = l->times_bytes;
    l->rotations_offset = l->ibm_offset + l->ibm_bytes;
    l->translations_offset = l->rotations_offset + l->rotations_bytes;
    l->total = l->translations_offset + l->translations_bytes;
    return 0;
}

/* ======================================================================
 * the binary data
 * ====================================================================== */

/* scratch: 18 doubles per joint (one frame's local pose, 7, and each
 * joint's previous written rotation, 4, beyond the rest's 7). */
static void fill_buffer(const bvh_clip *clip, const layout *l, double scale,
                        const double *rest_positions, double *scratch, unsigned char *bin)
{
    int joints = clip->joint_count;
    for (int k = 0; k < clip->frame_count; k++)
        le_put_f32(bin + l->times_offset + 4 * (size_t)k, k * clip->frame_time_s);

    /* inverse bind matrices, column-major: the rest pose's global rotations
     * are all the identity, so each inverse is a translation by -P */
    for (int j = 0; j < joints; j++) {
        unsigned char *m = bin + l->ibm_offset + 64 * (size_t)j;
        for (int e = 0; e < 16; e++) {
            int column = e / 4, row = e % 4;
            double v = row == column ? 1.0 : 0.0;
            if (column == 3 && row < 3)
                v = 0.0 - rest_positions[3 * j + row] * scale; /* +0, not -0 */
            le_put_f32(m + 4 * e, v);
        }
    }

    /* one track per joint, frames back to back: the rotations of every
     * joint but End Sites, the translations of joints with position
     * channels, each in joint order; filled one frame at a time */
    size_t frames = (size_t)clip->frame_count;
    double *local_rotations = scratch, *local_translations = scratch + 4 * (size_t)joints;
    double *previous = scratch + 7 * (size_t)joints;
    for (int j = 0; j < joints; j++)
        quat_identity(previous + 4 * j);
    for (size_t k = 0; k < frames; k++) {
        bvh_clip_frame_pose(clip, (int)k, local_rotations, local_translations);
        size_t rotated = 0, translated = 0;
        for (int j = 0; j < joints; j++) {
            const bvh_joint *joint = &clip->joints[j];
            if (!joint->end_site) {
                unsigned char *rotation = bin + l->rotations_offset + 16 * (rotated++ * frames + k);
                const double *q = local_rotations + 4 * j;
                double *last = previous + 4 * j;
                double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
                double dot = q[0] * last[0] + q[1] * last[1] + q[2] * last[2] + q[3] * last[3];
                double sign = dot < 0 ? -1.0 : 1.0; /* q and -q: the same rotation */
                for (int c = 0; c < 4; c++) {
                    last[c] = sign * q[c] / n;
                    le_put_f32(rotation + 4 * c, last[c]);
                }
            }
            if (has_position_channel(joint)) {
                unsigned char *translation =
                    bin + l->translations_offset + 12 * (translated++ * frames + k);
                const double *t = local_translations + 3 * j;
                for (int c = 0; c < 3; c++)
                    le_put_f32(translation + 4 * c, t[c] * scale);
            }
        }
    }
}

/* ======================================================================
 * the JSON
 * ====================================================================== */

/* jansson's setters take the value's reference even when they fail (and
 * fail on NULL), so a whole tree is built with `ok &= ...` and checked once. */
static bool set(json_t *object, const char *key, json_t *value)
{
    return object != NULL && json_object_set_new(object, key, value) == 0;
}

static bool append(json_t *array, json_t *value)
{
    return array != NULL && json_array_append_new(array, value) == 0;
}

static json_t *vec3_new(const double v[3], double scale)
{
    json_t *array = json_array();
    bool ok = true;
    for (int c = 0; c < 3; c++)
        ok &= append(array, json_real(v[c] * scale));
    if (!ok) {
        json_decref(array);
        return NULL;
    }
    return array;
}

static json_t *buffer_view_new(size_t offset, size_t length)
{
    return json_pack("{s:i, s:I, s:I}", "buffer", 0, "byteOffset", (json_int_t)offset,
                     "byteLength", (json_int_t)length);
}

static json_t *accessor_new(int view, size_t offset, int count, const char *type)
{
    return json_pack("{s:i, s:I, s:i, s:i, s:s}", "bufferView", view, "byteOffset",
                     (json_int_t)offset, "componentType", GL_FLOAT, "count", count, "type", type);
}

/* The node list: node j is joint j; node joint_count groups the roots when
 * the clip has more than one (a skin's joints need one common root). */
static bool add_nodes(json_t *root, const bvh_clip *clip, double scale, int *top_out)
{
    json_t *nodes = json_array();
    bool ok = set(root, "nodes", nodes);
    int roots = 0, first_root = -1;
    for (int j = 0; ok && j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        json_t *node = json_object();
        ok &= append(nodes, node);
        ok &= set(node, "name", json_string(joint->name));
        ok &= set(node, "translation", vec3_new(joint->offset, scale));
        if (joint->end_site)
            ok &= set(node, "extras", json_pack("{s:b}", "end_site", 1));
        if (joint->parent < 0) {
            roots++;
            if (first_root < 0)
                first_root = j;
            continue;
        }
        json_t *parent = json_array_get(nodes, (size_t)joint->parent);
        json_t *children = json_object_get(parent, "children");
        if (children == NULL) {
            children = json_array();
            ok &= set(parent, "children", children);
        }
        ok &= append(children, json_integer(j));
    }
    *top_out = first_root;
    if (ok && roots > 1) {
        json_t *group = json_pack("{s:s, s:[]}", "name", "bvh_roots", "children");
        ok &= append(nodes, group);
        for (int j = 0; ok && j < clip->joint_count; j++)
            if (clip->joints[j].parent < 0)
                ok &= append(json_object_get(group, "children"), json_integer(j));
        *top_out = clip->joint_count;
    }
    return ok;
}

static bool add_animation(json_t *root, const bvh_clip *clip, const layout *l, const char *name,
                          json_t *views, json_t *accessors)
{
    bool ok = true;
    int times_view = (int)json_array_size(views);
    ok &= append(views, buffer_view_new(l->times_offset, l->times_bytes));
    int rotations_view = (int)json_array_size(views);
    ok &= append(views, buffer_view_new(l->rotations_offset, l->rotations_bytes));
    int translations_view = -1;
    if (l->translated > 0) {
        translations_view = (int)json_array_size(views);
        ok &= append(views, buffer_view_new(l->translations_offset, l->translations_bytes));
    }
    /* min and max exactly as the float32 values in the buffer */
    float last = (float)((clip->frame_count - 1) * clip->frame_time_s);
    json_t *times = accessor_new(times_view, 0, clip->frame_count, "SCALAR");
    ok &= set(times, "min", json_pack("[f]", 0.0));
    ok &= set(times, "max", json_pack("[f]", (double)last));
    int times_accessor = (int)json_array_size(accessors);
    ok &= append(accessors, times);

    json_t *samplers = json_array(), *channels = json_array();
    json_t *animation = json_pack("{s:s, s:o, s:o}", "name", name, "samplers", samplers,
                                  "channels", channels);
    ok &= animation != NULL && set(root, "animations", json_pack("[o]", animation));
    size_t per_rotation = 16 * (size_t)clip->frame_count;
    size_t per_translation = 12 * (size_t)clip->frame_count;
    int rotation_index = 0, translation_index = 0;
    for (int j = 0; ok && j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        const char *paths[2] = {NULL, NULL};
        json_t *outputs[2] = {NULL, NULL};
        if (!joint->end_site) {
            paths[0] = "rotation";
            outputs[0] = accessor_new(rotations_view, per_rotation * (size_t)rotation_index++,
                                      clip->frame_count, "VEC4");
        }
        if (has_position_channel(joint)) {
            paths[1] = "translation";
            outputs[1] = accessor_new(translations_view,
                                      per_translation * (size_t)translation_index++,
                                      clip->frame_count, "VEC3");
        }
        for (int p = 0; ok && p < 2; p++) {
            if (paths[p] == NULL)
                continue;
            int output = (int)json_array_size(accessors);
            ok &= append(accessors, outputs[p]);
            int sampler = (int)json_array_size(samplers);
            ok &= append(samplers, json_pack("{s:i, s:i, s:s}", "input", times_accessor, "output",
                                             output, "interpolation", "LINEAR"));
            ok &= append(channels, json_pack("{s:i, s:{s:i, s:s}}", "sampler", sampler, "target",
                                             "node", j, "path", paths[p]));
        }
    }
    return ok;
}

static const char base64_alphabet[] =
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/* "data:application/octet-stream;base64,..." of `length` bytes: a new
 * string, or NULL when out of memory. */
static char *data_uri_new(const unsigned char *data, size_t length)
{
    static const char prefix[] = "data:application/octet-stream;base64,";
    size_t encoded = (length + 2) / 3 * 4;
    char *uri = malloc(sizeof prefix + encoded);
    if (uri == NULL)
        return NULL;
    memcpy(uri, prefix, sizeof prefix - 1);
    char *out = uri + sizeof prefix - 1;
    for (size_t i = 0; i < length; i += 3) {
        uint32_t group = (uint32_t)data[i] << 16;
        if (i + 1 < length)
            group |= (uint32_t)data[i + 1] << 8;
        if (i + 2 < length)
            group |= data[i + 2];
        *out++ = base64_alphabet[(group >> 18) & 63];
        *out++ = base64_alphabet[(group >> 12) & 63];
        *out++ = i + 1 < length ? base64_alphabet[(group >> 6) & 63] : '=';
        *out++ = i + 2 < length ? base64_alphabet[group & 63] : '=';
    }
    *out = '\0';
    return uri;
}

/* The whole JSON document (a new reference, or NULL when out of memory). */
static json_t *document_new(const bvh_clip *clip, const gltf_options *options, double scale,
                            const layout *l, const unsigned char *bin)
{
    const char *name = options->name ? options->name : "clip";
    bool metres = options->units == GLTF_UNITS_METRES;
    const char *assumed = !metres ? "clip"
                        : options->metres_per_unit > 0 ? "given"
                        : scale == 0.01 ? "centimetre" : "metre";
    json_t *root = json_object();
    bool ok = set(root, "asset",
                  json_pack("{s:s, s:s, s:{s:s, s:f, s:f, s:s, s:s}}", "version", "2.0",
                            "generator", "bvhd " BVHD_VERSION, "extras", "units",
                            metres ? "metres" : "clip", "scale", scale, "clip_height",
                            bvh_clip_height(clip), "up", "+Y", "assumed_clip_unit", assumed));
    int top = 0;
    ok &= add_nodes(root, clip, scale, &top);
    ok &= set(root, "scene", json_integer(0));
    ok &= set(root, "scenes", json_pack("[{s:s, s:[i]}]", "name", name, "nodes", top));

    json_t *views = json_array(), *accessors = json_array();
    ok &= set(root, "bufferViews", views);
    ok &= set(root, "accessors", accessors);
    int ibm_view = (int)json_array_size(views);
    ok &= append(views, buffer_view_new(l->ibm_offset, l->ibm_bytes));
    int ibm_accessor = (int)json_array_size(accessors);
    ok &= append(accessors, accessor_new(ibm_view, 0, clip->joint_count, "MAT4"));
    json_t *joints = json_array();
    for (int j = 0; ok && j < clip->joint_count; j++)
        ok &= append(joints, json_integer(j));
    ok &= set(root, "skins", json_pack("[{s:s, s:o, s:i, s:i}]", "name", name, "joints", joints,
                                       "inverseBindMatrices", ibm_accessor, "skeleton", top));
    if (ok && clip->frame_count > 0)
        ok &= add_animation(root, clip, l, name, views, accessors);

    json_t *buffer = json_pack("{s:I}", "byteLength", (json_int_t)l->total);
    ok &= set(root, "buffers", json_pack("[o]", buffer));
    if (ok && options->container == GLTF_EMBEDDED) {
        char *uri = data_uri_new(bin, l->total);
        ok &= uri != NULL && set(buffer, "uri", json_string(uri));
        free(uri);
    }
    if (!ok) {
        json_decref(root);
        return NULL;
    }
    return root;
}

/* ======================================================================
 * the container
 * ====================================================================== */

int gltf_write(const bvh_clip *clip, const gltf_options *options, unsigned char **data_out,
               size_t *length_out, bvhd_error *err)
{
    static const gltf_options defaults = {0};
    *data_out = NULL;
    *length_out = 0;
    if (options == NULL)
        options = &defaults;
    double scale = 1.0;
    if (options->units == GLTF_UNITS_METRES) {
        if (!(options->metres_per_unit >= 0) || !isfinite(options->metres_per_unit))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "metres per clip unit must be a positive number");
        scale = options->metres_per_unit > 0 ? options->metres_per_unit
                                             : gltf_guess_metres_per_unit(clip);
    }
    layout l;
    int rc = plan(clip, &l, err);
    if (rc)
        return rc;
    size_t joints = (size_t)clip->joint_count;
    double *rest = malloc(joints * (7 + 11) * sizeof *rest);
    unsigned char *bin = malloc(l.total);
    if (rest == NULL || bin == NULL) {
        free(rest);
        free(bin);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    fk_rest(clip, rest, rest + joints * 3);
    fill_buffer(clip, &l, scale, rest, rest + joints * 7, bin);
    free(rest);

    json_t *document = document_new(clip, options, scale, &l, bin);
    char *text = document ? json_dumps(document, JSON_COMPACT) : NULL;
    json_decref(document);
    if (text == NULL) {
        free(bin);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    size_t text_length = strlen(text);
    if (options->container == GLTF_EMBEDDED) {
        free(bin);
        *data_out = (unsigned char *)text;
        *length_out = text_length;
        return 0;
    }
    size_t json_padded = (text_length + 3) & ~(size_t)3;
    size_t bin_padded = (l.total + 3) & ~(size_t)3;
    size_t total = 12 + 8 + json_padded + 8 + bin_padded;
    unsigned char *glb = total <= UINT32_MAX ? malloc(total) : NULL;
    if (glb == NULL) {
        free(text);
        free(bin);
        return total > UINT32_MAX
                   ? bvhd_error_set(err, BVHD_E_LIMIT, 0, 0, "the asset would pass GLB's 4 GiB")
                   : bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    unsigned char *p = glb;
    le_put_u32(p, GLB_MAGIC);
    le_put_u32(p + 4, GLB_VERSION);
    le_put_u32(p + 8, (uint32_t)total);
    le_put_u32(p + 12, (uint32_t)json_padded);
    le_put_u32(p + 16, GLB_CHUNK_JSON);
    p += 20;
    memcpy(p, text, text_length);
    memset(p + text_length, ' ', json_padded - text_length);
    p += json_padded;
    le_put_u32(p, (uint32_t)bin_padded);
    le_put_u32(p + 4, GLB_CHUNK_BIN);
    p += 8;
    memcpy(p, bin, l.total);
    memset(p + l.total, 0, bin_padded - l.total);
    free(text);
    free(bin);
    *data_out = glb;
    *length_out = total;
    return 0;
}
