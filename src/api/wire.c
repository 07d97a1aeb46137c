/* wire.c - the output formats of bvhd into caller buffers (see wire.h). */
#include "api/wire.h"

#include <stdint.h>
#include <string.h>

#include "api/encode.h"
#include "api/jsonw.h"
#include "api/le_bytes.h"

/* ======================================================================
 * JSON: written by the streaming writer (api/jsonw.h) into the caller's
 * buffer, the bytes jansson's json_dumps would write
 * ====================================================================== */

static bool pose_valid(const wire_pose *pose)
{
    return pose && pose->clip && pose->clip->joint_count >= 0 &&
           (pose->clip->joint_count == 0 || (pose->positions && pose->orientations));
}

/* A writer over buf + offset with what is left of capacity (nothing when
 * offset is already past it, which only measures). */
static void writer_at(jsonw *w, int precision, char *buf, size_t offset, size_t capacity)
{
    if (buf == NULL || offset >= capacity)
        jsonw_init(w, NULL, 0, precision);
    else
        jsonw_init(w, buf + offset, capacity - offset, precision);
}

size_t wire_frame_json(const wire_pose *pose, int precision, char *buf, size_t capacity)
{
    if (!pose_valid(pose) || precision < 0 || precision > 31)
        return 0;
    jsonw w;
    writer_at(&w, precision, buf, 0, capacity);
    api_frame_write(&w, pose->clip, pose->frame, pose->time_s, pose->positions,
                    pose->orientations);
    return jsonw_finish(&w);
}

static size_t stream_head(const wire_stream_head *head, int precision, char *buf,
                          size_t capacity)
{
    jsonw w;
    writer_at(&w, precision, buf, 0, capacity);
    jsonw_object_begin(&w);
    jsonw_key(&w, "type");
    jsonw_string(&w, "frame");
    jsonw_key(&w, "clip");
    jsonw_string(&w, head->clip_id);
    jsonw_key(&w, "t");
    jsonw_real(&w, head->t);
    if (head->live) {
        jsonw_key(&w, "live");
        jsonw_bool(&w, true);
    }
    if (head->ik) {
        jsonw_key(&w, "ik");
        jsonw_object_begin(&w);
        jsonw_key(&w, "reached");
        jsonw_bool(&w, head->ik_reached);
        jsonw_key(&w, "error");
        jsonw_real(&w, head->ik_error);
        jsonw_key(&w, "iterations");
        jsonw_int(&w, head->ik_iterations);
        if (head->ik_trace) {
            jsonw_key(&w, "trace");
            size_t count = head->ik_iterations > 0 ? (size_t)head->ik_iterations : 0;
            jsonw_reals(&w, head->ik_trace, count);
        }
        jsonw_object_end(&w);
    }
    jsonw_object_end(&w);
    return jsonw_finish(&w);
}

/* The message is the head without its closing '}', a ',', and the FRAME
 * without its opening '{': head_length - 1 + frame_length bytes. */
size_t wire_stream_json(const wire_stream_head *head, const char *frame_json,
                        size_t frame_json_length, const wire_pose *pose, int precision,
                        char *buf, size_t capacity)
{
    if (head == NULL || head->clip_id == NULL || precision < 0 || precision > 31)
        return 0;
    if (frame_json ? frame_json_length < 2 || frame_json[0] != '{' ||
                         frame_json[frame_json_length - 1] != '}'
                   : !pose_valid(pose))
        return 0;
    size_t head_length = stream_head(head, precision, buf, capacity);
    if (head_length < 2)
        return 0;
    size_t join = head_length - 1; /* where the head's '}' was: the ',' goes here */
    size_t total;
    if (frame_json) {
        total = join + frame_json_length;
        if (total <= capacity)
            memcpy(buf + join + 1, frame_json + 1, frame_json_length - 1);
    } else {
        /* the FRAME is written over the head's '}', its '{' then becomes the ',' */
        jsonw w;
        writer_at(&w, precision, buf, join, capacity);
        api_frame_write(&w, pose->clip, pose->frame, pose->time_s, pose->positions,
                        pose->orientations);
        size_t frame_length = jsonw_finish(&w);
        if (frame_length < 2)
            return 0;
        total = join + frame_length;
    }
    if (total <= capacity)
        buf[join] = ',';
    return total;
}

/* ======================================================================
 * binary: fixed little-endian layouts, no allocation
 * ====================================================================== */

size_t wire_frames_json(const char *const *frames, const size_t *lengths, size_t count,
                        char *buf, size_t capacity)
{
    static const char head[] = "{\"frames\":[", tail[] = "]}";
    size_t need = sizeof head - 1 + sizeof tail - 1 + (count > 0 ? count - 1 : 0);
    for (size_t k = 0; k < count; k++) {
        if (lengths[k] < 2 || frames[k][0] != '{' || frames[k][lengths[k] - 1] != '}')
            return 0;
        need += lengths[k];
    }
    if (need > capacity)
        return need;
    char *p = buf;
    memcpy(p, head, sizeof head - 1);
    p += sizeof head - 1;
    for (size_t k = 0; k < count; k++) {
        if (k)
            *p++ = ',';
        memcpy(p, frames[k], lengths[k]);
        p += lengths[k];
    }
    memcpy(p, tail, sizeof tail - 1);
    return need;
}

size_t wire_f32_size(size_t count)
{
    return count > SIZE_MAX / 4 ? 0 : count * 4;
}

static void put_f32s(unsigned char *p, const double *values, size_t count)
{
    for (size_t i = 0; i < count; i++)
        le_put_f32(p + 4 * i, values[i]);
}

size_t wire_f32(const double *values, size_t count, unsigned char *buf, size_t capacity)
{
    size_t length = wire_f32_size(count);
    if (length == 0 || values == NULL)
        return 0;
    if (length <= capacity)
        put_f32s(buf, values, count);
    return length;
}

/* 32 + count × joints × floats_per_joint × 4, or 0 on overflow. */
static size_t frames_size(size_t count, size_t joints, size_t floats_per_joint)
{
    size_t per_frame = floats_per_joint * 4;
    if (joints != 0 && per_frame > SIZE_MAX / joints)
        return 0;
    per_frame *= joints;
    if (count != 0 && per_frame > (SIZE_MAX - WIRE_HEADER_BYTES) / count)
        return 0;
    return WIRE_HEADER_BYTES + count * per_frame;
}

size_t wire_bvhf_size(size_t count, size_t joints)
{
    return frames_size(count, joints, 3);
}

size_t wire_bvhf(const bvh_clip *clip, const double *positions, int from, int step, int count,
                 unsigned char *buf, size_t capacity)
{
    if (clip == NULL || from < 0 || step < 1 || count < 0 || clip->joint_count < 0)
        return 0;
    if (count > 0 &&
        (positions == NULL || from >= clip->frame_count ||
         (long long)(count - 1) * step >= (long long)clip->frame_count - from))
        return 0;
    size_t joints = (size_t)clip->joint_count;
    size_t length = wire_bvhf_size((size_t)count, joints);
    if (length == 0 || length > capacity)
        return length;
    memcpy(buf, "BVHF", 4);
    le_put_u32(buf + 4, 1);
    le_put_u32(buf + 8, (uint32_t)count);
    le_put_u32(buf + 12, (uint32_t)joints);
    le_put_u32(buf + 16, (uint32_t)from);
    le_put_u32(buf + 20, (uint32_t)step);
    le_put_f32(buf + 24, clip->frame_time_s);
    le_put_u32(buf + 28, 0);
    unsigned char *p = buf + WIRE_HEADER_BYTES;
    for (int k = 0; k < count; k++, p += joints * 12)
        put_f32s(p, positions + ((size_t)from + (size_t)k * (size_t)step) * joints * 3,
                 joints * 3);
    return length;
}

size_t wire_bvhs_size(int version, size_t joints)
{
    if (version == 1)
        return frames_size(1, joints, 3);
    if (version == 2)
        return frames_size(1, joints, 7);
    return 0;
}

size_t wire_bvhs(int version, const wire_stream_head *head, const wire_pose *pose,
                 unsigned char *buf, size_t capacity)
{
    if (head == NULL || pose == NULL || pose->clip == NULL || pose->clip->joint_count < 0)
        return 0;
    size_t joints = (size_t)pose->clip->joint_count;
    if (joints > 0 && (pose->positions == NULL || (version == 2 && pose->orientations == NULL)))
        return 0;
    size_t length = wire_bvhs_size(version, joints);
    uint32_t iterations = head->ik && head->ik_iterations > 0 ? (uint32_t)head->ik_iterations : 0u;
    if (iterations > 0xffffu)
        iterations = 0xffffu;
    size_t traced = head->ik_trace && length ? iterations : 0;
    if (length == 0 || length + traced * 4 > capacity)
        return length ? length + traced * 4 : 0;
    memcpy(buf, "BVHS", 4);
    le_put_u32(buf + 4, (uint32_t)version);
    le_put_u32(buf + 8, (uint32_t)pose->frame);
    le_put_u32(buf + 12, (uint32_t)joints);
    le_put_f64(buf + 16, head->t);
    uint32_t flags = (head->ik ? 1u : 0u) | (head->ik && head->ik_reached ? 2u : 0u);
    le_put_u32(buf + 24, flags | iterations << 16);
    le_put_f32(buf + 28, head->ik ? head->ik_error : 0.0);
    put_f32s(buf + WIRE_HEADER_BYTES, pose->positions, joints * 3);
    if (version == 2)
        put_f32s(buf + WIRE_HEADER_BYTES + joints * 12, pose->orientations, joints * 4);
    if (traced)
        put_f32s(buf + length, head->ik_trace, traced);
    return length + traced * 4;
}

size_t wire_ws_header(size_t payload_length, bool binary, unsigned char *buf, size_t capacity)
{
    size_t length = payload_length < 126 ? 2 : payload_length <= 0xffff ? 4 : 10;
    if (length > capacity)
        return length;
    buf[0] = (unsigned char)(0x80 | (binary ? 0x2 : 0x1)); /* FIN, opcode */
    if (length == 2) {
        buf[1] = (unsigned char)payload_length;
    } else {
        buf[1] = length == 4 ? 126 : 127;
        for (size_t k = 2; k < length; k++) /* big-endian: the most significant first */
            buf[k] = (unsigned char)((uint64_t)payload_length >> (8 * (length - 1 - k)));
    }
    return length;
}
