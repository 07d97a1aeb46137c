/* test_jsonw.c - the streaming JSON writer (src/api/jsonw.{h,c}) and the
 * encoders built on it (api_frame_write, api_ik_result_write).
 *
 * Each output is compared byte for byte with jansson's json_dumps of the
 * same object built with jansson, and parsed back with jansson and
 * compared with json_equal. Fixed buffers are checked for the wire.h
 * contract: the length needed is returned, nothing is written past
 * capacity.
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
#include "api/ik_run.h"
#include "api/jsonw.h"
#include "core/bvh.h"
#include "core/fk.h"
#include "support.h"

static char *dump(const json_t *value, int precision)
{
    return json_dumps(value, JSON_COMPACT | JSON_ENCODE_ANY | JSON_REAL_PRECISION(precision));
}

/* The writer's text equals jansson's dump of `expected` and parses back to it. */
static void assert_same_as_jansson(jsonw *w, const json_t *expected, int precision)
{
    size_t length;
    char *mine = jsonw_take(w, &length);
    assert_non_null(mine);
    char *theirs = dump(expected, precision);
    assert_non_null(theirs);
    assert_string_equal(mine, theirs);
    assert_int_equal(length, strlen(theirs));
    /* parsed back, it is the object (its reals as rounded to `precision`
     * digits, i.e. jansson's own text parsed) */
    json_error_t err;
    json_t *back = json_loadb(mine, length, JSON_DECODE_ANY, &err);
    json_t *rounded = json_loads(theirs, JSON_DECODE_ANY, &err);
    assert_non_null(back);
    assert_non_null(rounded);
    assert_true(json_equal(back, rounded));
    if (precision == 17) /* 17 digits round-trip every double */
        assert_true(json_equal(back, expected));
    json_decref(back);
    json_decref(rounded);
    free(mine);
    free(theirs);
}

static void test_strings_escaped_as_jansson(void **state)
{
    (void)state;
    const char *strings[] = {
        "", "plain", "quote \" and backslash \\", "slash / stays", "\b\f\n\r\t",
        "\x01\x02\x1f\x7f", "caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80", "LeftUpLeg",
        "{\"json\": [1, 2]}",
    };
    jsonw w;
    jsonw_init_growing(&w, 4, 7);
    json_t *expected = json_object();
    jsonw_object_begin(&w);
    for (size_t i = 0; i < sizeof strings / sizeof strings[0]; i++) {
        char key[16];
        snprintf(key, sizeof key, "k%zu\n", i);
        jsonw_key(&w, key);
        jsonw_string(&w, strings[i]);
        json_object_set_new(expected, key, json_string(strings[i]));
    }
    jsonw_object_end(&w);
    assert_same_as_jansson(&w, expected, 7);
    json_decref(expected);
}

/* Keys (jsonw_key and JSONW_KEY) and strings with and without escapes at
 * every capacity up to the text's length: the length needed, nothing past
 * capacity, and at full capacity jansson's bytes. */
/* Write with `write` into a fixed buffer of every capacity from 0 to the
 * length of `expected`: the length reported is always the whole text's,
 * nothing at or past the capacity is touched, and at full capacity the
 * bytes are `expected`. */
typedef void (*jsonw_writer)(jsonw *w, void *cls);
static void check_every_capacity(jsonw_writer write, void *cls, const char *expected,
                                 int precision)
{
    size_t length = strlen(expected);
    char *buf = malloc(length + 16);
    assert_non_null(buf);
    for (size_t capacity = 0; capacity <= length; capacity++) {
        memset(buf, 0xA5, length + 16);
        jsonw w;
        jsonw_init(&w, capacity ? buf : NULL, capacity, precision);
        write(&w, cls);
        assert_int_equal(jsonw_finish(&w), length);
        for (size_t i = capacity; i < length + 16; i++)
            assert_int_equal((unsigned char)buf[i], 0xA5);
        if (capacity == length)
            assert_memory_equal(buf, expected, length);
    }
    free(buf);
}

/* `write` gives jansson's bytes of `expected` at every fixed capacity and
 * growing from `initial` bytes. */
static void check_fixed_and_growing(jsonw_writer write, void *cls, const json_t *expected,
                                    int precision, size_t initial)
{
    char *text = dump(expected, precision);
    check_every_capacity(write, cls, text, precision);
    free(text);
    jsonw w;
    jsonw_init_growing(&w, initial, precision);
    write(&w, cls);
    assert_same_as_jansson(&w, expected, precision);
}

static void write_keys_and_strings(jsonw *w, void *cls)
{
    (void)cls;
    jsonw_object_begin(w);
    JSONW_KEY(w, "solver");
    jsonw_string(w, "ccd");
    jsonw_key(w, "chain");
    jsonw_array_begin(w);
    jsonw_string(w, "LeftUpLeg");
    jsonw_string(w, "tab\there \"quoted\" \x7f caf\xc3\xa9");
    jsonw_string(w, "");
    jsonw_array_end(w);
    JSONW_KEY(w, "limits");
    jsonw_string(w, "human");
    jsonw_key(w, "k\n");
    jsonw_null(w);
    jsonw_object_end(w);
}

static void test_keys_and_strings_fixed_buffer(void **state)
{
    (void)state;
    json_t *object = json_pack("{s:s, s:[s,s,s], s:s, s:n}", "solver", "ccd", "chain",
                               "LeftUpLeg", "tab\there \"quoted\" \x7f caf\xc3\xa9", "",
                               "limits", "human", "k\n");
    assert_non_null(object);
    check_fixed_and_growing(write_keys_and_strings, NULL, object, 7, 1);
    json_decref(object);
}

/* jsonw_repeat: an earlier value written again, at every fixed capacity
 * (refused when that value is not all in the buffer; the caller writes
 * it anew) and growing from a small buffer (the copy survives the
 * buffer's move). */
static void write_repeated(jsonw *w, void *cls)
{
    (void)cls;
    static const double v[3] = {1.5, -2.25, 1e-7};
    jsonw_array_begin(w);
    jsonw_int(w, 7);
    size_t from = w->length + 1; /* after the comma */
    jsonw_reals(w, v, 3);
    size_t length = w->length - from;
    for (int i = 0; i < 40; i++)
        if (!jsonw_repeat(w, from, length))
            jsonw_reals(w, v, 3);
    jsonw_array_end(w);
}

static void test_repeat(void **state)
{
    (void)state;
    json_t *expected = json_array();
    json_array_append_new(expected, json_integer(7));
    for (int i = 0; i < 41; i++)
        json_array_append_new(expected, json_pack("[f,f,f]", 1.5, -2.25, 1e-7));
    check_fixed_and_growing(write_repeated, NULL, expected, 12, 8);
    jsonw w;
    jsonw_init_growing(&w, 8, 12);
    assert_false(jsonw_repeat(&w, 0, 1)); /* nothing written yet */
    jsonw_discard(&w);
    json_decref(expected);
}

static void test_invalid_utf8_and_non_finite(void **state)
{
    (void)state;
    /* what jansson refuses, the writer still writes as valid JSON */
    jsonw w;
    jsonw_init_growing(&w, 16, 7);
    jsonw_array_begin(&w);
    jsonw_string(&w, "bad \xff \xc0\xaf \xed\xa0\x80 end");
    jsonw_real(&w, NAN);
    jsonw_real(&w, -INFINITY);
    jsonw_array_end(&w);
    size_t length;
    char *text = jsonw_take(&w, &length);
    assert_string_equal(text,
                        "[\"bad \\ufffd \\ufffd\\ufffd \\ufffd\\ufffd\\ufffd end\",null,null]");
    json_error_t err;
    json_t *back = json_loadb(text, length, 0, &err);
    assert_non_null(back);
    json_decref(back);
    free(text);
}

static void test_values_and_nesting(void **state)
{
    (void)state;
    for (int precision = 0; precision <= 17; precision++) {
        jsonw w;
        jsonw_init_growing(&w, 1, precision);
        jsonw_object_begin(&w);
        jsonw_key(&w, "ints");
        jsonw_array_begin(&w);
        jsonw_int(&w, 0);
        jsonw_int(&w, -9223372036854775807LL - 1);
        jsonw_int(&w, 42);
        jsonw_array_end(&w);
        jsonw_key(&w, "reals");
        const double reals[] = {0.1, -0.0, 1e300, 5e-324, 123456.789, 1.0 / 3.0};
        jsonw_reals(&w, reals, 6);
        jsonw_key(&w, "empty");
        jsonw_reals(&w, reals, 0);
        jsonw_key(&w, "nested");
        jsonw_object_begin(&w);
        jsonw_key(&w, "t");
        jsonw_bool(&w, true);
        jsonw_key(&w, "f");
        jsonw_bool(&w, false);
        jsonw_key(&w, "n");
        jsonw_null(&w);
        jsonw_key(&w, "o");
        jsonw_object_begin(&w);
        jsonw_object_end(&w);
        jsonw_object_end(&w);
        jsonw_key(&w, "raw");
        jsonw_raw(&w, "{\"a\":1}", 7);
        jsonw_object_end(&w);
        json_t *expected = json_pack(
            "{s:[I,I,I], s:[f,f,f,f,f,f], s:[], s:{s:b, s:b, s:n, s:{}}, s:{s:i}}", "ints",
            (json_int_t)0, (json_int_t)(-9223372036854775807LL - 1), (json_int_t)42, "reals",
            0.1, -0.0, 1e300, 5e-324, 123456.789, 1.0 / 3.0, "empty", "nested", "t", 1, "f", 0,
            "n", "o", "raw", "a", 1);
        assert_non_null(expected);
        assert_same_as_jansson(&w, expected, precision);
        json_decref(expected);
    }
}

static void test_misuse_fails(void **state)
{
    (void)state;
    jsonw w;
    char buf[64];
    jsonw_init(&w, buf, sizeof buf, 7);
    jsonw_object_begin(&w);
    assert_int_equal(jsonw_finish(&w), 0); /* still open */
    jsonw_init(&w, buf, sizeof buf, 7);
    jsonw_array_end(&w);
    assert_int_equal(jsonw_finish(&w), 0); /* nothing to close */
    jsonw_init(&w, buf, sizeof buf, 7);
    jsonw_object_begin(&w);
    jsonw_key(&w, "a");
    jsonw_object_end(&w);
    assert_int_equal(jsonw_finish(&w), 0); /* a key without a value */
    jsonw_init(&w, buf, sizeof buf, 7);
    for (int i = 0; i < JSONW_MAX_DEPTH + 1; i++)
        jsonw_array_begin(&w);
    assert_int_equal(jsonw_finish(&w), 0); /* too deep */
}

/* The FRAME of a clip's frame at every capacity up to the text's length:
 * the length needed comes back, nothing past capacity is touched, and the
 * complete text is jansson's. */
struct frame_args {
    const bvh_clip *clip;
    const double *pose;
};

/* FRAME 2 of args' clip at 0.5 s from its pose */
static void frame_2(jsonw *w, void *cls)
{
    const struct frame_args *a = cls;
    size_t joints = (size_t)a->clip->joint_count;
    api_frame_write(w, a->clip, 2, 0.5, a->pose, a->pose + joints * 3);
}

static void test_frame_fixed_buffer(void **state)
{
    (void)state;
    bvh_clip *clip = support_clip(support_reach_bvh);
    size_t joints = (size_t)clip->joint_count;
    double *pose = malloc(joints * 7 * sizeof *pose);
    fk_frame(clip, 2, pose, pose + joints * 3);
    json_t *object = api_frame_new(clip, 2, 0.5, pose, pose + joints * 3);
    char *expected = dump(object, 7);
    struct frame_args args = {clip, pose};
    check_every_capacity(frame_2, &args, expected, 7);
    free(expected);
    json_decref(object);
    free(pose);
    bvh_clip_free(clip);
}

/* POST /ik's result: the streaming encoder writes jansson's bytes of the
 * same solution, on every solver. */
static void test_ik_result_same_as_jansson(void **state)
{
    (void)state;
    bvh_clip *clip = support_clip(support_reach_bvh);
    const ik_solver solvers[] = {IK_CCD, IK_FABRIK, IK_DLS, IK_TWO_BONE};
    for (size_t i = 0; i < sizeof solvers / sizeof solvers[0]; i++) {
        ik_request request = {.source = IK_POSE_FRAME, .frame = 1};
        strcpy(request.goal.start, solvers[i] == IK_TWO_BONE ? "UpperArm" : "Chest");
        strcpy(request.goal.end, solvers[i] == IK_TWO_BONE ? "Hand" : "Hand_end");
        request.goal.target[0] = 8;
        request.goal.target[1] = 16;
        request.goal.target[2] = 3;
        request.goal.options.solver = solvers[i];
        ik_solution solution;
        bvhd_error err = {0};
        assert_int_equal(ik_run_solve(clip, &request, &solution, &err), 0);
        json_t *expected = api_ik_result_new(&solution);
        assert_non_null(expected);
        json_object_set_new(expected, "clip", json_string("reach \"arm\""));
        jsonw w;
        jsonw_init_growing(&w, 64, 12);
        api_ik_result_write(&w, &solution, "reach \"arm\"");
        assert_same_as_jansson(&w, expected, 12);
        json_decref(expected);
        ik_solution_fini(&solution);
    }
    bvh_clip_free(clip);
}

/* Each array of vectors of a result whose first vector has the same bits
 * as the doubles just before it in memory (a root at the origin after a
 * zero root translation): the first vector is written, not taken for a
 * repeat of a vector before the array (regression: "positions":[,[...). */
static void test_ik_result_first_vector_after_equal_memory(void **state)
{
    (void)state;
    bvh_clip *clip = support_clip(support_reach_bvh);
    size_t joints = (size_t)clip->joint_count;
    ik_request request = {.source = IK_POSE_FRAME, .frame = 1};
    strcpy(request.goal.start, "Chest");
    strcpy(request.goal.end, "Hand_end");
    request.goal.target[0] = 8;
    request.goal.target[1] = 16;
    request.goal.target[2] = 3;
    ik_solution solution;
    bvhd_error err = {0};
    assert_int_equal(ik_run_solve(clip, &request, &solution, &err), 0);
    /* each vector array moved behind a copy of its own first vector */
    double *positions = malloc((joints + 1) * 3 * sizeof *positions);
    double *orientations = malloc((joints + 1) * 4 * sizeof *orientations);
    double *rotations = malloc((joints + 1) * 4 * sizeof *rotations);
    memcpy(positions + 3, solution.positions, joints * 3 * sizeof *positions);
    memcpy(positions, solution.positions, 3 * sizeof *positions);
    memcpy(orientations + 4, solution.orientations, joints * 4 * sizeof *orientations);
    memcpy(orientations, solution.orientations, 4 * sizeof *orientations);
    memcpy(rotations + 4, solution.rotations, joints * 4 * sizeof *rotations);
    memcpy(rotations, solution.rotations, 4 * sizeof *rotations);
    ik_solution moved = solution;
    moved.positions = positions + 3;
    moved.orientations = orientations + 4;
    moved.rotations = rotations + 4;
    json_t *expected = api_ik_result_new(&moved);
    assert_non_null(expected);
    jsonw w;
    jsonw_init_growing(&w, 64, 12);
    api_ik_result_write(&w, &moved, NULL);
    assert_same_as_jansson(&w, expected, 12);
    json_decref(expected);
    free(positions);
    free(orientations);
    free(rotations);
    ik_solution_fini(&solution);
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_strings_escaped_as_jansson),
        cmocka_unit_test(test_keys_and_strings_fixed_buffer),
        cmocka_unit_test(test_repeat),
        cmocka_unit_test(test_invalid_utf8_and_non_finite),
        cmocka_unit_test(test_values_and_nesting),
        cmocka_unit_test(test_misuse_fails),
        cmocka_unit_test(test_frame_fixed_buffer),
        cmocka_unit_test(test_ik_result_same_as_jansson),
        cmocka_unit_test(test_ik_result_first_vector_after_equal_memory),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
