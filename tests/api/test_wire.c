/* test_wire.c - the output formats (src/api/wire.{h,c}).
 *
 * A three-joint clip parsed from text and posed by FK; each format is
 * checked byte by byte where it is fixed (headers), decoded back where it
 * carries numbers (float32 against the doubles rounded to float32, JSON
 * parsed with jansson), and against today's encoders where the bytes must
 * not change (FRAME JSON = api_frame_new + json_dumps). Every writer is
 * also called to measure (capacity 0) and with one byte too few, and must
 * then write nothing (binary) or nothing past capacity (JSON).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "api/encode.h"
#include "api/wire.h"
#include "core/bvh.h"
#include "core/fk.h"

/* Hips (6 channels) → Knee (3) → End Site: 3 joints, 3 frames. */
static const char clip_text[] =
    "HIERARCHY\n"
    "ROOT Hips\n"
    "{\n"
    "  OFFSET 0 0 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Knee\n"
    "  {\n"
    "    OFFSET 0.1 -10.5 0.3\n"
    "    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n"
    "    {\n"
    "      OFFSET 0 -9.25 0.125\n"
    "    }\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames: 3\n"
    "Frame Time: 0.0333333\n"
    "1.5 90.25 -2 0 0 0 0 0 0\n"
    "1.75 90.5 -1.875 10 -20 30 45.5 5 -7\n"
    "2.0 91.0 -1.5 -33.3 12.7 1.1 -60 0.5 89.9\n";

enum { PRECISION = 12, SENTINEL = 0xA5 };

typedef struct {
    bvh_clip *clip;
    int joints;
    double *positions;     /* frames × joints × 3 */
    double *orientations;  /* frames × joints × 4 */
    double *rest_positions;
    double *rest_orientations;
} fixture;

static int setup(void **state)
{
    fixture *f = calloc(1, sizeof *f);
    assert_non_null(f);
    bvhd_error err = {0};
    assert_int_equal(bvh_parse(clip_text, strlen(clip_text), NULL, &f->clip, &err), 0);
    f->joints = f->clip->joint_count;
    assert_int_equal(f->joints, 3);
    assert_int_equal(f->clip->frame_count, 3);
    size_t j = (size_t)f->joints, frames = (size_t)f->clip->frame_count;
    f->positions = calloc(frames * j * 3, sizeof(double));
    f->orientations = calloc(frames * j * 4, sizeof(double));
    f->rest_positions = calloc(j * 3, sizeof(double));
    f->rest_orientations = calloc(j * 4, sizeof(double));
    assert_non_null(f->positions);
    assert_non_null(f->orientations);
    assert_non_null(f->rest_positions);
    assert_non_null(f->rest_orientations);
    assert_int_equal(fk_frames(f->clip, 0, (int)frames, 1, f->positions, f->orientations), 3);
    fk_rest(f->clip, f->rest_positions, f->rest_orientations);
    *state = f;
    return 0;
}

static int teardown(void **state)
{
    fixture *f = *state;
    bvh_clip_free(f->clip);
    free(f->positions);
    free(f->orientations);
    free(f->rest_positions);
    free(f->rest_orientations);
    free(f);
    return 0;
}

static wire_pose frame_pose(const fixture *f, int frame)
{
    size_t j = (size_t)f->joints;
    if (frame < 0)
        return (wire_pose){f->clip, -1, 0.0, f->rest_positions, f->rest_orientations};
    return (wire_pose){f->clip, frame, frame * f->clip->frame_time_s,
                       f->positions + (size_t)frame * j * 3,
                       f->orientations + (size_t)frame * j * 4};
}

/* ---- decoding helpers --------------------------------------------------------- */

static uint32_t get_u32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static float get_f32(const unsigned char *p)
{
    uint32_t bits = get_u32(p);
    float value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

static double get_f64(const unsigned char *p)
{
    uint64_t bits = (uint64_t)get_u32(p) | (uint64_t)get_u32(p + 4) << 32;
    double value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

/* count float32 at p equal the doubles rounded to float32 (exactly). */
static void assert_f32s(const unsigned char *p, const double *expected, size_t count)
{
    for (size_t i = 0; i < count; i++) {
        float got = get_f32(p + 4 * i);
        if (got != (float)expected[i])
            fail_msg("float %zu = %.9g, expected (float)%.17g = %.9g", i, (double)got,
                     expected[i], (double)(float)expected[i]);
        /* and the rounding stays within float32's half-ulp of the double */
        assert_true(fabs((double)got - expected[i]) <= fabs(expected[i]) * 0x1p-24 + 1e-45);
    }
}

static void assert_all_sentinel(const unsigned char *p, size_t from, size_t to)
{
    for (size_t i = from; i < to; i++)
        if (p[i] != SENTINEL)
            fail_msg("byte %zu was written (0x%02x)", i, p[i]);
}

/* Measure (capacity 0, writes nothing), write with exactly the size, and
 * with one byte too few (nothing past capacity; for binary, nothing at all).
 * Returns a new buffer holding the output (caller frees). */
typedef size_t (*writer)(const void *args, unsigned char *buf, size_t capacity);

static unsigned char *check_contract(writer write, const void *args, bool binary,
                                     size_t *length_out)
{
    unsigned char probe[8];
    memset(probe, SENTINEL, sizeof probe);
    size_t length = write(args, probe, 0);
    assert_true(length > 0);
    assert_all_sentinel(probe, 0, sizeof probe);
    assert_int_equal(write(args, NULL, 0), length);

    unsigned char *small = malloc(length + 16);
    assert_non_null(small);
    memset(small, SENTINEL, length + 16);
    assert_int_equal(write(args, small, length - 1), length);
    assert_all_sentinel(small, binary ? 0 : length - 1, length + 16);
    free(small);

    unsigned char *out = malloc(length + 16);
    assert_non_null(out);
    memset(out, SENTINEL, length + 16);
    assert_int_equal(write(args, out, length), length);
    assert_all_sentinel(out, length, length + 16);
    /* a larger buffer gives the same bytes */
    unsigned char *large = malloc(length + 64);
    assert_non_null(large);
    assert_int_equal(write(args, large, length + 64), length);
    assert_memory_equal(large, out, length);
    free(large);
    *length_out = length;
    return out;
}

/* ---- FRAME JSON ---------------------------------------------------------------- */

typedef struct {
    wire_pose pose;
    int precision;
} frame_args;

static size_t write_frame_json(const void *args, unsigned char *buf, size_t capacity)
{
    const frame_args *a = args;
    return wire_frame_json(&a->pose, a->precision, (char *)buf, capacity);
}

static char *reference_frame_json(const wire_pose *pose, int precision)
{
    json_t *object = api_frame_new(pose->clip, pose->frame, pose->time_s, pose->positions,
                                   pose->orientations);
    assert_non_null(object);
    char *text = json_dumps(object, JSON_COMPACT | JSON_REAL_PRECISION(precision));
    json_decref(object);
    assert_non_null(text);
    return text;
}

static void assert_json_vectors(json_t *list, const double *values, int count, int width,
                                double relative)
{
    assert_true(json_is_array(list));
    assert_int_equal(json_array_size(list), count);
    for (int i = 0; i < count; i++) {
        json_t *item = json_array_get(list, (size_t)i);
        assert_int_equal(json_array_size(item), width);
        for (int k = 0; k < width; k++) {
            double expected = values[i * width + k];
            double got = json_number_value(json_array_get(item, (size_t)k));
            if (!(fabs(got - expected) <= fabs(expected) * relative + 1e-300))
                fail_msg("[%d][%d] = %.17g, expected %.17g", i, k, got, expected);
        }
    }
}

/* FRAME fields of `object` carry the pose's numbers. */
static void assert_frame_fields(json_t *object, const wire_pose *pose, double relative)
{
    assert_int_equal(json_integer_value(json_object_get(object, "frame")), pose->frame);
    assert_true(json_is_real(json_object_get(object, "time")));
    double time_s = json_real_value(json_object_get(object, "time"));
    assert_true(fabs(time_s - pose->time_s) <= fabs(pose->time_s) * relative);
    int joints = pose->clip->joint_count;
    assert_json_vectors(json_object_get(object, "positions"), pose->positions, joints, 3, relative);
    assert_json_vectors(json_object_get(object, "orientations"), pose->orientations, joints, 4,
                        relative);
}

static void test_frame_json_matches_api_frame_new(void **state)
{
    const fixture *f = *state;
    const int precisions[] = {PRECISION, 6, 17, 0};
    for (int frame = -1; frame < f->clip->frame_count; frame++)
        for (size_t p = 0; p < sizeof precisions / sizeof *precisions; p++) {
            frame_args args = {frame_pose(f, frame), precisions[p]};
            size_t length;
            unsigned char *text = check_contract(write_frame_json, &args, false, &length);
            char *expected = reference_frame_json(&args.pose, precisions[p]);
            assert_int_equal(length, strlen(expected));
            assert_memory_equal(text, expected, length);
            free(expected);
            free(text);
        }
}

static void test_frame_json_parses_to_the_pose(void **state)
{
    const fixture *f = *state;
    for (int frame = -1; frame < f->clip->frame_count; frame++) {
        frame_args args = {frame_pose(f, frame), PRECISION};
        size_t length;
        unsigned char *text = check_contract(write_frame_json, &args, false, &length);
        json_error_t error;
        json_t *object = json_loadb((const char *)text, length, 0, &error);
        if (object == NULL)
            fail_msg("not JSON: %s", error.text);
        assert_int_equal(json_object_size(object), 4);
        assert_frame_fields(object, &args.pose, 1e-11);
        json_decref(object);
        free(text);
    }
    /* the rest pose is frame -1 at time 0 */
    frame_args rest = {frame_pose(f, -1), PRECISION};
    char buf[4096];
    size_t length = wire_frame_json(&rest.pose, PRECISION, buf, sizeof buf);
    assert_true(length > 0 && length < sizeof buf);
    assert_true(strncmp(buf, "{\"frame\":-1,\"time\":0.0,\"positions\":[[", 37) == 0);
}

static void test_frame_json_refuses_a_pose_without_buffers(void **state)
{
    const fixture *f = *state;
    wire_pose pose = {f->clip, 0, 0.0, NULL, NULL};
    char buf[16];
    assert_int_equal(wire_frame_json(&pose, PRECISION, buf, sizeof buf), 0);
    assert_int_equal(wire_frame_json(NULL, PRECISION, buf, sizeof buf), 0);
}

/* ---- stream JSON frame ------------------------------------------------------------- */

typedef struct {
    wire_stream_head head;
    const char *frame_json;
    size_t frame_json_length;
    const wire_pose *pose;
    int precision;
} stream_args;

static size_t write_stream_json(const void *args, unsigned char *buf, size_t capacity)
{
    const stream_args *a = args;
    return wire_stream_json(&a->head, a->frame_json, a->frame_json_length, a->pose, a->precision,
                            (char *)buf, capacity);
}

/* The message as stream.c built it before wire_stream_json: the head and
 * the FRAME dumped separately, joined by dropping "}" and "{" for ",". */
static char *reference_stream_json(const wire_stream_head *h, const char *frame_text,
                                   int precision)
{
    json_t *head = json_pack("{s:s, s:s, s:f}", "type", "frame", "clip", h->clip_id, "t", h->t);
    assert_non_null(head);
    if (h->live)
        json_object_set_new(head, "live", json_true());
    if (h->ik)
        json_object_set_new(head, "ik", json_pack("{s:b, s:f, s:i}", "reached", h->ik_reached,
                                                  "error", h->ik_error, "iterations",
                                                  h->ik_iterations));
    char *head_text = json_dumps(head, JSON_COMPACT | JSON_REAL_PRECISION(precision));
    json_decref(head);
    assert_non_null(head_text);
    size_t head_length = strlen(head_text), frame_length = strlen(frame_text);
    char *joined = malloc(head_length + frame_length + 1);
    assert_non_null(joined);
    memcpy(joined, head_text, head_length - 1);
    joined[head_length - 1] = ',';
    memcpy(joined + head_length, frame_text + 1, frame_length); /* with its NUL */
    free(head_text);
    return joined;
}

static void test_stream_json_from_text_and_from_pose(void **state)
{
    const fixture *f = *state;
    const wire_stream_head heads[] = {
        {.clip_id = "walk", .t = 0.0},
        {.clip_id = "walk", .t = 1.0 / 3.0, .live = true},
        {.clip_id = "a.b-c_d", .t = 0.05, .ik = true, .ik_reached = true, .ik_error = 1.25e-4,
         .ik_iterations = 7},
        {.clip_id = "walk", .t = 2.5, .live = true, .ik = true, .ik_reached = false,
         .ik_error = 3.75, .ik_iterations = 100000},
    };
    for (size_t h = 0; h < sizeof heads / sizeof *heads; h++)
        for (int frame = 0; frame < f->clip->frame_count; frame++) {
            wire_pose pose = frame_pose(f, frame);
            char *frame_text = reference_frame_json(&pose, PRECISION);
            char *expected = reference_stream_json(&heads[h], frame_text, PRECISION);

            stream_args from_text = {heads[h], frame_text, strlen(frame_text), NULL, PRECISION};
            size_t length;
            unsigned char *text = check_contract(write_stream_json, &from_text, false, &length);
            assert_int_equal(length, strlen(expected));
            assert_memory_equal(text, expected, length);
            free(text);

            stream_args from_pose = {heads[h], NULL, 0, &pose, PRECISION};
            text = check_contract(write_stream_json, &from_pose, false, &length);
            assert_int_equal(length, strlen(expected));
            assert_memory_equal(text, expected, length);

            /* and it reads back as the head fields plus the FRAME fields */
            json_error_t error;
            json_t *object = json_loadb((const char *)text, length, 0, &error);
            if (object == NULL)
                fail_msg("not JSON: %s", error.text);
            assert_string_equal(json_string_value(json_object_get(object, "type")), "frame");
            assert_string_equal(json_string_value(json_object_get(object, "clip")),
                                heads[h].clip_id);
            assert_true(fabs(json_real_value(json_object_get(object, "t")) - heads[h].t) <=
                        1e-11 * fabs(heads[h].t));
            assert_int_equal(json_is_true(json_object_get(object, "live")), heads[h].live);
            if (!heads[h].live)
                assert_null(json_object_get(object, "live"));
            json_t *ik = json_object_get(object, "ik");
            if (heads[h].ik) {
                assert_int_equal(json_is_true(json_object_get(ik, "reached")),
                                 heads[h].ik_reached);
                assert_true(fabs(json_real_value(json_object_get(ik, "error")) -
                                 heads[h].ik_error) <= 1e-11 * heads[h].ik_error);
                assert_int_equal(json_integer_value(json_object_get(ik, "iterations")),
                                 heads[h].ik_iterations);
            } else {
                assert_null(ik);
            }
            assert_int_equal(json_object_size(object),
                             3 + heads[h].live + heads[h].ik + 4);
            assert_frame_fields(object, &pose, 1e-11);
            json_decref(object);
            free(text);
            free(expected);
            free(frame_text);
        }
}

/* One byte too few at every boundary: inside the head, at the join, inside
 * the FRAME. Nothing past capacity is touched and the size is the same. */
static void test_stream_json_every_short_capacity(void **state)
{
    const fixture *f = *state;
    wire_pose pose = frame_pose(f, 1);
    stream_args args = {{.clip_id = "walk", .t = 0.5}, NULL, 0, &pose, PRECISION};
    size_t length = write_stream_json(&args, NULL, 0);
    assert_true(length > 0);
    unsigned char *buf = malloc(length + 8);
    assert_non_null(buf);
    for (size_t capacity = 0; capacity < length; capacity++) {
        memset(buf, SENTINEL, length + 8);
        assert_int_equal(write_stream_json(&args, buf, capacity), length);
        assert_all_sentinel(buf, capacity, length + 8);
    }
    free(buf);
}

static void test_stream_json_refuses_bad_frame_text(void **state)
{
    (void)state;
    wire_stream_head head = {.clip_id = "walk"};
    char buf[256];
    assert_int_equal(wire_stream_json(&head, "[1]", 3, NULL, PRECISION, buf, sizeof buf), 0);
    assert_int_equal(wire_stream_json(&head, "{", 1, NULL, PRECISION, buf, sizeof buf), 0);
    assert_int_equal(wire_stream_json(&head, NULL, 0, NULL, PRECISION, buf, sizeof buf), 0);
    head.clip_id = NULL;
    assert_int_equal(wire_stream_json(&head, "{}", 2, NULL, PRECISION, buf, sizeof buf), 0);
}

/* ---- f32 ---------------------------------------------------------------------------- */

typedef struct {
    const double *values;
    size_t count;
} f32_args;

static size_t write_f32(const void *args, unsigned char *buf, size_t capacity)
{
    const f32_args *a = args;
    return wire_f32(a->values, a->count, buf, capacity);
}

static void test_f32_is_the_floats_and_nothing_else(void **state)
{
    const fixture *f = *state;
    f32_args args = {f->positions, (size_t)f->clip->frame_count * (size_t)f->joints * 3};
    size_t length;
    unsigned char *bytes = check_contract(write_f32, &args, true, &length);
    assert_int_equal(length, args.count * 4);
    assert_int_equal(wire_f32_size(args.count), length);
    assert_f32s(bytes, f->positions, args.count);
    free(bytes);
    /* 1.0f is 0x3f800000, little-endian */
    const double one = 1.0;
    unsigned char four[4];
    assert_int_equal(wire_f32(&one, 1, four, sizeof four), 4);
    assert_memory_equal(four, "\x00\x00\x80\x3f", 4);
}

/* ---- BVHF ------------------------------------------------------------------------------- */

typedef struct {
    const fixture *f;
    int from, step, count;
} bvhf_args;

static size_t write_bvhf(const void *args, unsigned char *buf, size_t capacity)
{
    const bvhf_args *a = args;
    return wire_bvhf(a->f->clip, a->f->positions, a->from, a->step, a->count, buf, capacity);
}

static void test_bvhf_header_and_positions(void **state)
{
    const fixture *f = *state;
    const bvhf_args cases[] = {{f, 0, 1, 3}, {f, 0, 2, 2}, {f, 1, 5, 1}, {f, 2, 1, 1},
                               {f, 3, 1, 0}};
    size_t joints = (size_t)f->joints;
    for (size_t c = 0; c < sizeof cases / sizeof *cases; c++) {
        size_t length;
        unsigned char *body = check_contract(write_bvhf, &cases[c], true, &length);
        assert_int_equal(length, 32 + (size_t)cases[c].count * joints * 12);
        assert_int_equal(wire_bvhf_size((size_t)cases[c].count, joints), length);
        assert_memory_equal(body, "BVHF", 4);
        assert_int_equal(get_u32(body + 4), 1);
        assert_int_equal(get_u32(body + 8), cases[c].count);
        assert_int_equal(get_u32(body + 12), joints);
        assert_int_equal(get_u32(body + 16), cases[c].from);
        assert_int_equal(get_u32(body + 20), cases[c].step);
        assert_true(get_f32(body + 24) == (float)f->clip->frame_time_s);
        assert_int_equal(get_u32(body + 28), 0);
        for (int k = 0; k < cases[c].count; k++) {
            int frame = cases[c].from + k * cases[c].step;
            assert_f32s(body + 32 + (size_t)k * joints * 12,
                        f->positions + (size_t)frame * joints * 3, joints * 3);
        }
        /* the positions are byte for byte the f32 dump of those frames */
        if (cases[c].step == 1 && cases[c].count > 0) {
            unsigned char dump[3 * 3 * 12];
            size_t n = (size_t)cases[c].count * joints * 3;
            assert_int_equal(wire_f32(f->positions + (size_t)cases[c].from * joints * 3, n, dump,
                                      sizeof dump),
                             n * 4);
            assert_memory_equal(body + 32, dump, n * 4);
        }
        free(body);
    }
}

static void test_bvhf_refuses_ranges_outside_the_clip(void **state)
{
    const fixture *f = *state;
    unsigned char buf[512];
    memset(buf, SENTINEL, sizeof buf);
    assert_int_equal(wire_bvhf(f->clip, f->positions, 0, 1, 4, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhf(f->clip, f->positions, 0, 2, 3, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhf(f->clip, f->positions, 3, 1, 1, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhf(f->clip, f->positions, -1, 1, 1, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhf(f->clip, f->positions, 0, 0, 1, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhf(f->clip, f->positions, 0, 1, -1, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhf(f->clip, f->positions, 2, 2147483647, 2, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhf(NULL, f->positions, 0, 1, 1, buf, sizeof buf), 0);
    assert_all_sentinel(buf, 0, sizeof buf);
    /* sizes that do not fit a size_t are refused, not wrapped */
    assert_int_equal(wire_bvhf_size(SIZE_MAX / 8, 1024), 0);
    assert_int_equal(wire_f32_size(SIZE_MAX / 2), 0);
}

/* ---- BVHS -------------------------------------------------------------------------------- */

typedef struct {
    int version;
    wire_stream_head head;
    wire_pose pose;
} bvhs_args;

static size_t write_bvhs(const void *args, unsigned char *buf, size_t capacity)
{
    const bvhs_args *a = args;
    return wire_bvhs(a->version, &a->head, &a->pose, buf, capacity);
}

static void test_bvhs_versions_1_and_2(void **state)
{
    const fixture *f = *state;
    size_t joints = (size_t)f->joints;
    const wire_stream_head heads[] = {
        {.t = 2.0},
        {.t = 0.1, .ik = true, .ik_reached = true, .ik_error = 0.001, .ik_iterations = 12},
        {.t = 1.0 / 3.0, .ik = true, .ik_error = 4.5, .ik_iterations = 70000},
        /* without IK the IK fields are not sent even when set */
        {.t = 0.5, .ik = false, .ik_reached = true, .ik_error = 9.0, .ik_iterations = 3},
    };
    const uint32_t expected_flags[] = {0, 1u | 2u | 12u << 16, 1u | 0xffffu << 16, 0};
    const double expected_error[] = {0.0, 0.001, 4.5, 0.0};
    for (int version = 1; version <= 2; version++)
        for (size_t h = 0; h < sizeof heads / sizeof *heads; h++)
            for (int frame = 0; frame < f->clip->frame_count; frame++) {
                bvhs_args args = {version, heads[h], frame_pose(f, frame)};
                size_t length;
                unsigned char *data = check_contract(write_bvhs, &args, true, &length);
                assert_int_equal(length, 32 + joints * (version == 1 ? 12 : 28));
                assert_int_equal(wire_bvhs_size(version, joints), length);
                assert_memory_equal(data, "BVHS", 4);
                assert_int_equal(get_u32(data + 4), version);
                assert_int_equal(get_u32(data + 8), frame);
                assert_int_equal(get_u32(data + 12), joints);
                assert_true(get_f64(data + 16) == heads[h].t);
                assert_int_equal(get_u32(data + 24), expected_flags[h]);
                assert_true(get_f32(data + 28) == (float)expected_error[h]);
                assert_f32s(data + 32, args.pose.positions, joints * 3);
                if (version == 2) {
                    assert_f32s(data + 32 + joints * 12, args.pose.orientations, joints * 4);
                    /* unit quaternions survive float32 rounding */
                    for (size_t j = 0; j < joints; j++) {
                        const unsigned char *q = data + 32 + joints * 12 + j * 16;
                        double norm = 0;
                        for (int k = 0; k < 4; k++)
                            norm += (double)get_f32(q + 4 * k) * get_f32(q + 4 * k);
                        assert_true(fabs(norm - 1.0) < 1e-6);
                    }
                }
                free(data);
            }
}

/* The stream's ik result carries the solve's trace (the error after each
 * iteration): "ik.trace" in JSON, f32 values after the body in binary, so a
 * client plots the solve it sees without a second POST /ik. */
static void test_stream_ik_trace_json_and_binary(void **state)
{
    const fixture *f = *state;
    size_t joints = (size_t)f->joints;
    const double trace[3] = {2.5, 0.125, 0.0009765625};
    wire_stream_head head = {.clip_id = "walk", .t = 0.5, .ik = true, .ik_reached = true,
                             .ik_error = trace[2], .ik_iterations = 3, .ik_trace = trace};
    wire_pose pose = frame_pose(f, 1);
    stream_args json_args = {head, NULL, 0, &pose, PRECISION};
    size_t length;
    unsigned char *text = check_contract(write_stream_json, &json_args, false, &length);
    json_t *message = json_loadb((const char *)text, length, 0, NULL);
    assert_non_null(message);
    json_t *got = json_object_get(json_object_get(message, "ik"), "trace");
    assert_int_equal(json_array_size(got), 3);
    for (size_t i = 0; i < 3; i++)
        assert_true(json_real_value(json_array_get(got, i)) == trace[i]);
    json_decref(message);
    free(text);
    for (int version = 1; version <= 2; version++) {
        bvhs_args args = {version, head, pose};
        unsigned char *data = check_contract(write_bvhs, &args, true, &length);
        size_t body = wire_bvhs_size(version, joints);
        assert_int_equal(length, body + 3 * 4);
        assert_int_equal(get_u32(data + 24) >> 16, 3);
        for (size_t i = 0; i < 3; i++)
            assert_true(get_f32(data + body + 4 * i) == (float)trace[i]);
        free(data);
    }
    /* without IK no trace, even when one is given */
    head.ik = false;
    bvhs_args off = {2, head, pose};
    unsigned char *data = check_contract(write_bvhs, &off, true, &length);
    assert_int_equal(length, wire_bvhs_size(2, joints));
    free(data);
}

static void test_bvhs_version_1_is_todays_header(void **state)
{
    const fixture *f = *state;
    /* docs/STREAM.md's example header: frame 60, 27 joints, t = 2.0, no IK;
     * here with our 3 joints: "BVHS" 01000000 02000000 03000000, t, 0, 0 */
    bvhs_args args = {1, {.t = 2.0}, frame_pose(f, 2)};
    unsigned char data[32 + 3 * 12];
    assert_int_equal(write_bvhs(&args, data, sizeof data), sizeof data);
    static const unsigned char header[32] = {
        'B', 'V', 'H', 'S', 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0,
        0,   0,   0,   0,   0, 0, 0, 0x40, 0, 0, 0, 0, 0, 0, 0, 0};
    assert_memory_equal(data, header, 32);
}

static void test_bvhs_refuses_other_versions(void **state)
{
    const fixture *f = *state;
    unsigned char buf[512];
    memset(buf, SENTINEL, sizeof buf);
    wire_stream_head head = {.t = 0.0};
    wire_pose pose = frame_pose(f, 0);
    assert_int_equal(wire_bvhs(0, &head, &pose, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhs(3, &head, &pose, buf, sizeof buf), 0);
    assert_int_equal(wire_bvhs_size(3, 3), 0);
    pose.orientations = NULL;
    assert_int_equal(wire_bvhs(2, &head, &pose, buf, sizeof buf), 0);
    assert_all_sentinel(buf, 0, sizeof buf);
    /* version 1 needs no orientations */
    assert_int_equal(wire_bvhs(1, &head, &pose, buf, sizeof buf), 32 + 3 * 12);
}

/* RFC 6455, section 5.7's unmasked examples, and the length boundaries of
 * section 5.2 (7 bits up to 125; 126 and 16 bits up to 65535; 127 and 64
 * bits beyond). */
static void test_ws_header_is_rfc_6455s(void **state)
{
    (void)state;
    static const struct {
        size_t length;
        bool binary;
        size_t size;
        unsigned char bytes[10];
    } cases[] = {
        {5, false, 2, {0x81, 0x05}},                  /* 5.7: "Hello", unmasked */
        {256, true, 4, {0x82, 0x7e, 0x01, 0x00}},     /* 5.7: 256 bytes binary */
        {65536, true, 10, {0x82, 0x7f, 0, 0, 0, 0, 0, 0x01, 0x00, 0x00}}, /* 5.7: 64 KiB */
        {125, false, 2, {0x81, 0x7d}},                /* the 7-bit form's last */
        {126, false, 4, {0x81, 0x7e, 0x00, 0x7e}},    /* the 16-bit form's first */
        {65535, false, 4, {0x81, 0x7e, 0xff, 0xff}},  /* and its last */
        {0x123456789, false, 10, {0x81, 0x7f, 0, 0, 0, 0x01, 0x23, 0x45, 0x67, 0x89}},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        unsigned char buf[10];
        assert_int_equal(wire_ws_header(cases[k].length, cases[k].binary, buf, sizeof buf),
                         cases[k].size);
        assert_memory_equal(buf, cases[k].bytes, cases[k].size);
    }
    /* too small: measured, nothing written */
    unsigned char buf[10];
    memset(buf, 0xaa, sizeof buf);
    assert_int_equal(wire_ws_header(300, true, buf, 3), 4);
    assert_int_equal(wire_ws_header(300, true, NULL, 0), 4);
    for (size_t k = 0; k < sizeof buf; k++)
        assert_int_equal(buf[k], 0xaa);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_frame_json_matches_api_frame_new),
        cmocka_unit_test(test_frame_json_parses_to_the_pose),
        cmocka_unit_test(test_frame_json_refuses_a_pose_without_buffers),
        cmocka_unit_test(test_stream_json_from_text_and_from_pose),
        cmocka_unit_test(test_stream_json_every_short_capacity),
        cmocka_unit_test(test_stream_json_refuses_bad_frame_text),
        cmocka_unit_test(test_f32_is_the_floats_and_nothing_else),
        cmocka_unit_test(test_bvhf_header_and_positions),
        cmocka_unit_test(test_bvhf_refuses_ranges_outside_the_clip),
        cmocka_unit_test(test_bvhs_versions_1_and_2),
        cmocka_unit_test(test_bvhs_version_1_is_todays_header),
        cmocka_unit_test(test_stream_ik_trace_json_and_binary),
        cmocka_unit_test(test_bvhs_refuses_other_versions),
        cmocka_unit_test(test_ws_header_is_rfc_6455s),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
