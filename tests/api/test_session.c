/* test_session.c - the stream protocol of one connection (server/session.c)
 * driven without sockets: a fake clock, and io callbacks that record what
 * the connection would carry. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <jansson.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/ik_run.h"
#include "core/vmc_pose.h"
#include "server/session.h"
#include "support.h"

enum { MAX_RECORDED = 64 };

typedef struct {
    json_t *controls[MAX_RECORDED];  /* parsed control messages, in order */
    bool after_frame[MAX_RECORDED];
    int control_count;
    unsigned char *frame;            /* the last frame */
    size_t frame_length;
    bool frame_binary;
    int frames;
    double delay;                    /* the last schedule request (-1: cancelled) */
    long long dropped;
    int ended;                       /* io.ended calls */
} recorder;

static void rec_control(void *cls, const char *text, size_t length, bool after_frame)
{
    recorder *r = cls;
    json_error_t jerr;
    json_t *m = json_loadb(text, length, 0, &jerr);
    if (m == NULL)
        fail_msg("a control message that is not JSON: %.*s", (int)length, text);
    assert_true(r->control_count < MAX_RECORDED);
    r->after_frame[r->control_count] = after_frame;
    r->controls[r->control_count++] = m;
}

static void rec_frame(void *cls, grid_frame *frame)
{
    recorder *r = cls;
    free(r->frame);
    r->frame = malloc(frame->length + 1);
    memcpy(r->frame, frame->bytes, frame->length);
    r->frame[frame->length] = '\0';
    r->frame_length = frame->length;
    r->frame_binary = frame->binary;
    r->frames++;
}

static void rec_schedule(void *cls, double delay)
{
    ((recorder *)cls)->delay = delay;
}

static void rec_dropped(void *cls, long long count)
{
    ((recorder *)cls)->dropped += count;
}

static void rec_ended(void *cls)
{
    ((recorder *)cls)->ended++;
}

typedef struct {
    store *clips;
    recorder rec;
    session ss;
    double now;
} fixture;

static int setup(void **state)
{
    fixture *f = calloc(1, sizeof *f);
    f->clips = store_new(7);
    store_entry_release(support_publish(f->clips, "reach", support_reach_bvh));
    store_entry_release(support_publish(f->clips, "victim", support_reach_bvh));
    session_io io = {&f->rec, rec_control, rec_frame, rec_schedule, rec_dropped, rec_ended};
    session_init(&f->ss, f->clips, 7, &io);
    f->now = 100.0;
    *state = f;
    return 0;
}

static int teardown(void **state)
{
    fixture *f = *state;
    session_fini(&f->ss);
    for (int i = 0; i < f->rec.control_count; i++)
        json_decref(f->rec.controls[i]);
    free(f->rec.frame);
    store_free(f->clips);
    free(f);
    return 0;
}

static void say(fixture *f, const char *text)
{
    session_on_message(&f->ss, text, strlen(text), f->now, 1.7e9);
}

/* The last control message; fails when none arrived since `mark`. */
static json_t *last_control(fixture *f, int mark)
{
    if (f->rec.control_count <= mark)
        fail_msg("no control message");
    return f->rec.controls[f->rec.control_count - 1];
}

static const char *field(json_t *m, const char *key)
{
    return json_string_value(json_object_get(m, key));
}

/* Fire the timer `dt` seconds later (as the connection would). */
static void tick(fixture *f, double dt)
{
    f->now += dt;
    session_on_timer(&f->ss, f->now, 1.7e9);
}

/* The last frame as parsed JSON (the caller decrefs). */
static json_t *last_frame(fixture *f)
{
    assert_false(f->rec.frame_binary);
    json_t *m = json_loadb((const char *)f->rec.frame, f->rec.frame_length, 0, NULL);
    assert_non_null(m);
    return m;
}

static void test_hello_subscribe_frames(void **state)
{
    fixture *f = *state;
    session_hello(&f->ss);
    json_t *hello = last_control(f, 0);
    assert_string_equal(field(hello, "type"), "hello");
    assert_int_equal(json_array_size(json_object_get(hello, "clips")), 2);
    say(f, "{\"type\":\"subscribe\",\"clip\":\"reach\",\"fps\":8}");
    json_t *sub = last_control(f, 1);
    assert_string_equal(field(sub, "type"), "subscribed");
    assert_true(json_number_value(json_object_get(sub, "fps")) == 8);
    assert_true(f->rec.delay == 0.0); /* frame 0 at once */
    tick(f, 0);
    json_t *frame = last_frame(f);
    assert_string_equal(field(frame, "type"), "frame");
    assert_int_equal(json_integer_value(json_object_get(frame, "frame")), 0);
    json_decref(frame);
    assert_true(fabs(f->rec.delay - 0.125) < 1e-9);
    tick(f, 0.125); /* 0.125 s: between frames 0 and 1 of 0.25 s */
    frame = last_frame(f);
    assert_true(fabs(json_number_value(json_object_get(frame, "t")) - 0.125) < 1e-9);
    json_decref(frame);
    /* a schedule 1 s behind skips ahead and counts the skipped frames */
    tick(f, 1.125 + 1.0);
    assert_true(f->rec.dropped >= 7);
}

/* The use-after-free of issue 10: IK, ik_clear, the clip replaced by a
 * smaller skeleton, the same IK again. */
static void test_replaced_clip_rebinds_everything(void **state)
{
    fixture *f = *state;
    say(f, "{\"type\":\"subscribe\",\"clip\":\"victim\",\"fps\":30}");
    tick(f, 0);
    const char *ik = "{\"type\":\"ik\",\"start\":\"UpperArm\",\"end\":\"Hand_end\",\"target\":[8,16,3]}";
    say(f, ik);
    tick(f, 1.0 / 30);
    json_t *frame = last_frame(f);
    assert_non_null(json_object_get(frame, "ik"));
    json_decref(frame);
    say(f, "{\"type\":\"ik_clear\"}");
    store_entry_release(support_publish(f->clips, "victim", support_tiny_bvh));
    tick(f, 1.0 / 30);
    frame = last_frame(f);
    assert_int_equal(json_array_size(json_object_get(frame, "positions")), 3);
    json_decref(frame);
    int mark = f->rec.control_count;
    say(f, ik);
    json_t *error = last_control(f, mark);
    assert_string_equal(field(error, "type"), "error");
    assert_string_equal(field(error, "code"), "not_found");
    assert_non_null(strstr(field(error, "message"), "UpperArm"));
    tick(f, 1.0 / 30);
    frame = last_frame(f);
    assert_null(json_object_get(frame, "ik"));
    assert_int_equal(json_array_size(json_object_get(frame, "positions")), 3);
    json_decref(frame);

    /* IK on, then the clip replaced by one without the chain: one error, IK
     * off, frames go on */
    store_entry_release(support_publish(f->clips, "victim", support_reach_bvh));
    tick(f, 1.0 / 30);
    say(f, ik);
    tick(f, 1.0 / 30);
    frame = last_frame(f);
    assert_non_null(json_object_get(frame, "ik"));
    json_decref(frame);
    store_entry_release(support_publish(f->clips, "victim", support_four_bvh));
    mark = f->rec.control_count;
    tick(f, 1.0 / 30);
    error = last_control(f, mark);
    assert_string_equal(field(error, "code"), "not_found");
    assert_non_null(strstr(field(error, "message"), "ik is off: the clip was replaced"));
    frame = last_frame(f);
    assert_null(json_object_get(frame, "ik"));
    assert_int_equal(json_array_size(json_object_get(frame, "positions")), 4);
    json_decref(frame);
    tick(f, 1.0 / 30);
    assert_int_equal(f->rec.control_count, mark + 1); /* said once */
    assert_false(f->ss.ik_on);
    assert_null(f->ss.bound.plan);

    /* a deleted clip ends the subscription and cancels the timer */
    assert_int_equal(store_remove(f->clips, "victim"), 0);
    tick(f, 1.0 / 30);
    error = last_control(f, mark + 1);
    assert_string_equal(field(error, "code"), "clip_deleted");
    assert_true(f->rec.delay < 0);
    assert_false(f->ss.subscribed);
    assert_int_equal(f->rec.ended, 1); /* the connection dropped its waiting frame */
}

/* A stream skips the lookup of its clip while the store's generation is the
 * one it last found its binding current at: that must keep every outcome a
 * lookup per frame had. A change to another clip keeps the binding, a
 * resubscription looks afresh, a replacement of its own clip is followed at
 * the next frame and its removal ends the stream. (That the lookups are
 * skipped is the profile's to show, not this test's.) */
static size_t frame_joints(fixture *f)
{
    json_t *frame = last_frame(f);
    size_t n = json_array_size(json_object_get(frame, "positions"));
    json_decref(frame);
    return n;
}

static void test_follows_the_store_generation(void **state)
{
    fixture *f = *state;
    unsigned long g0 = store_generation(f->clips);
    store_entry_release(store_get(f->clips, "reach"));
    assert_true(store_generation(f->clips) == g0); /* a lookup changes nothing */
    say(f, "{\"type\":\"subscribe\",\"clip\":\"reach\",\"fps\":30}");
    tick(f, 0);
    size_t reach_joints = frame_joints(f);
    assert_true(reach_joints > 4);
    store_entry_release(support_publish(f->clips, "other", support_tiny_bvh));
    assert_true(store_generation(f->clips) > g0);
    tick(f, 1.0 / 30);
    assert_int_equal(frame_joints(f), reach_joints); /* another clip: the same binding */
    say(f, "{\"type\":\"subscribe\",\"clip\":\"victim\",\"fps\":30}");
    tick(f, 0);
    store_entry_release(support_publish(f->clips, "reach", support_tiny_bvh));
    tick(f, 1.0 / 30);
    assert_int_equal(frame_joints(f), reach_joints); /* victim is not reach */
    say(f, "{\"type\":\"subscribe\",\"clip\":\"reach\",\"fps\":30}");
    tick(f, 0);
    assert_int_equal(frame_joints(f), 3); /* the replacement, looked up afresh */
    for (int i = 0; i < 3; i++)
        tick(f, 1.0 / 30);
    store_entry_release(support_publish(f->clips, "reach", support_four_bvh));
    tick(f, 1.0 / 30);
    assert_int_equal(frame_joints(f), 4); /* followed at the next frame */
    unsigned long g1 = store_generation(f->clips);
    assert_int_equal(store_remove(f->clips, "other"), 0);
    assert_true(store_generation(f->clips) > g1);
    tick(f, 1.0 / 30);
    assert_int_equal(frame_joints(f), 4);
    int mark = f->rec.control_count;
    assert_int_equal(store_remove(f->clips, "reach"), 0);
    tick(f, 1.0 / 30);
    assert_string_equal(field(last_control(f, mark), "code"), "clip_deleted");
    assert_false(f->ss.subscribed);
}

/* The stream's ik and POST /ik are one decoder and one solver call: the
 * same request, limits included, gives the same error. */
static void test_ik_is_post_ik(void **state)
{
    fixture *f = *state;
    say(f, "{\"type\":\"subscribe\",\"clip\":\"reach\"}");
    say(f, "{\"type\":\"pause\"}");
    say(f, "{\"type\":\"seek\",\"frame\":1}");
    const char *fields = "\"start\":\"UpperArm\",\"end\":\"Hand_end\",\"target\":[2,20,9],"
                         "\"iterations\":50,\"limits\":[{\"joint\":\"Forearm\",\"max_angle\":5}]";
    char message[512], body[512];
    snprintf(message, sizeof message, "{\"type\":\"ik\",%s}", fields);
    snprintf(body, sizeof body, "{\"clip\":\"reach\",\"frame\":1,%s}", fields);
    int frames = f->rec.frames;
    say(f, message);
    assert_int_equal(f->rec.frames, frames + 1); /* paused: the solved pose at once */
    json_t *frame = last_frame(f);
    double streamed = json_number_value(json_object_get(json_object_get(frame, "ik"), "error"));
    json_decref(frame);

    ik_http_request request;
    api_error err = {0};
    assert_int_equal(api_decode_ik(body, strlen(body), &request, &err), API_OK);
    bvh_clip *clip = support_clip(support_reach_bvh);
    ik_summary with_limits, without;
    assert_int_equal(ik_run(clip, &request.ik, NULL, &with_limits, NULL), 0);
    request.ik.goal.limit_count = 0;
    assert_int_equal(ik_run(clip, &request.ik, NULL, &without, NULL), 0);
    bvh_clip_free(clip);
    api_ik_http_request_fini(&request);
    assert_true(fabs(streamed - with_limits.error) < 1e-6 * (1 + with_limits.error));
    assert_true(with_limits.error - without.error > 0.5);

    int mark = f->rec.control_count;
    snprintf(message, sizeof message, "{\"type\":\"ik\",%s,\"bogus\":1}", fields);
    say(f, message);
    assert_string_equal(field(last_control(f, mark), "message"), "$.bogus: unknown field");
    /* a refused ik message changes nothing: the IK in use goes on */
    mark = f->rec.control_count;
    say(f, "{\"type\":\"ik\",\"start\":\"UpperArm\",\"end\":\"Tail\",\"target\":[1,2,3]}");
    assert_string_equal(field(last_control(f, mark), "code"), "not_found");
    assert_true(f->ss.ik_on);
    assert_non_null(f->ss.bound.plan);
    say(f, "{\"type\":\"seek\",\"frame\":1}");
    frame = last_frame(f);
    assert_true(fabs(json_number_value(json_object_get(json_object_get(frame, "ik"), "error")) - streamed) < 1e-9);
    json_decref(frame);
}

static void test_seek_acks_report_the_state(void **state)
{
    fixture *f = *state;
    static const struct {
        const char *subscribe, *seek;
        double t;
        int frame;
    } cases[] = {
        {"{\"type\":\"subscribe\",\"clip\":\"reach\",\"loop\":false}", "{\"type\":\"seek\",\"frame\":9}", 0.75, 3},
        {"{\"type\":\"subscribe\",\"clip\":\"reach\"}", "{\"type\":\"seek\",\"frame\":9}", 0.25, 1},
        {"{\"type\":\"subscribe\",\"clip\":\"reach\",\"loop\":false}", "{\"type\":\"seek\",\"t\":-5}", 0, 0},
        {"{\"type\":\"subscribe\",\"clip\":\"reach\"}", "{\"type\":\"seek\",\"t\":-0.5}", 0.5, 2},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        say(f, cases[i].subscribe);
        say(f, "{\"type\":\"pause\"}");
        int mark = f->rec.control_count;
        say(f, cases[i].seek);
        json_t *ack = last_control(f, mark);
        assert_string_equal(field(ack, "of"), "seek");
        double t = json_number_value(json_object_get(ack, "t"));
        if (fabs(t - cases[i].t) > 1e-9)
            fail_msg("%s %s: ack t %g, want %g", cases[i].subscribe, cases[i].seek, t, cases[i].t);
        json_t *frame = last_frame(f);
        assert_int_equal(json_integer_value(json_object_get(frame, "frame")), cases[i].frame);
        assert_true(fabs(json_number_value(json_object_get(frame, "t")) - t) < 1e-9);
        json_decref(frame);
    }
}

static void test_end_follows_the_last_frame(void **state)
{
    fixture *f = *state;
    say(f, "{\"type\":\"subscribe\",\"clip\":\"reach\",\"loop\":false,\"fps\":4}");
    for (int i = 0; i < 4; i++)
        tick(f, i ? 0.25 : 0);
    json_t *end = last_control(f, 0);
    assert_string_equal(field(end, "type"), "end");
    assert_true(f->rec.after_frame[f->rec.control_count - 1]);
    assert_true(fabs(json_number_value(json_object_get(end, "t")) - 0.75) < 1e-9);
    json_t *frame = last_frame(f);
    assert_int_equal(json_integer_value(json_object_get(frame, "frame")), 3);
    json_decref(frame);
    assert_true(f->ss.play.paused && f->ss.play.ended);
    assert_true(f->rec.delay == 0.5); /* only the watch for a deleted clip */
}

static void test_table_rules_and_formats(void **state)
{
    fixture *f = *state;
    say(f, "{\"type\":\"pause\"}");
    assert_string_equal(field(last_control(f, 0), "message"), "'pause' needs a subscription first");
    say(f, "{\"type\":\"subscribe\",\"clip\":\"reach\",\"live\":true}");
    int mark = f->rec.control_count;
    say(f, "{\"type\":\"seek\",\"t\":1}");
    assert_string_equal(field(last_control(f, mark), "message"),
                        "a live subscription follows the shared clock: 'seek' does not apply");
    say(f, "{\"type\":\"ping\"}");
    assert_string_equal(field(last_control(f, mark), "type"), "pong");

    for (int version = 1; version <= 2; version++) {
        char text[128];
        snprintf(text, sizeof text,
                 "{\"type\":\"subscribe\",\"clip\":\"reach\",\"format\":\"binary\",\"binary_version\":%d}",
                 version);
        say(f, text);
        assert_int_equal(json_integer_value(json_object_get(last_control(f, 0), "binary_version")),
                         version);
        tick(f, 0);
        assert_true(f->rec.frame_binary);
        assert_memory_equal(f->rec.frame, "BVHS", 4);
        assert_int_equal(f->rec.frame[4], version);
        assert_int_equal(f->rec.frame_length, 32 + 8 * (version == 2 ? 28 : 12));
    }
    session_on_binary(&f->ss);
    assert_string_equal(field(last_control(f, 0), "message"), "messages to the server are JSON text");
}

/* ---- the VMC mirror, with a recording output ------------------------------ */

typedef struct {
    char target[256];
    int opens, closes, sends;
    vmc_frame last;
    double last_time;
} vmc_recorder;

static vmc_recorder vmc_rec;

static int vmc_rec_open(const char *target, void **sink_out, bvhd_error *err)
{
    (void)err;
    snprintf(vmc_rec.target, sizeof vmc_rec.target, "%s", target);
    vmc_rec.opens++;
    *sink_out = &vmc_rec;
    return 0;
}

static int vmc_rec_send(void *sink, const vmc_frame *frame, double time_s, bvhd_error *err)
{
    (void)err;
    assert_ptr_equal(sink, &vmc_rec);
    vmc_rec.last = *frame;
    vmc_rec.last_time = time_s;
    vmc_rec.sends++;
    return 0;
}

static void vmc_rec_close(void *sink)
{
    assert_ptr_equal(sink, &vmc_rec);
    vmc_rec.closes++;
}

static const session_vmc_ops vmc_rec_ops = {vmc_rec_open, vmc_rec_send, vmc_rec_close};
static const char allowed_targets[2][SESSION_VMC_TARGET_MAX] = {"127.0.0.1:39539", "[::1]:39540"};

/* The CMU walk from the shared corpus as clip "walk", or false (skip). */
static bool publish_walk(fixture *f)
{
    const char *dir = getenv("BVHD_SHARED_BVH");
    char path[1024];
    snprintf(path, sizeof path, "%s/cmu_cgspeed_12_01_walk.bvh", dir ? dir : "../shared/bvh");
    FILE *file = fopen(path, "rb");
    if (file == NULL) {
        const char *ci = getenv("CI");
        if (ci && strcmp(ci, "true") == 0)
            fail_msg("the shared corpus is missing: %s", path);
        printf("# skipped: %s is missing\n", path);
        return false;
    }
    static char text[1 << 20];
    size_t length = fread(text, 1, sizeof text - 1, file);
    fclose(file);
    text[length] = '\0';
    store_entry_release(support_publish(f->clips, "walk", text));
    return true;
}

static void test_vmc_refusals(void **state)
{
    fixture *f = *state;
    say(f, "{\"type\":\"vmc\",\"to\":\"127.0.0.1:39539\"}");
    assert_string_equal(field(last_control(f, 0), "message"), "'vmc' needs a subscription first");
    say(f, "{\"type\":\"subscribe\",\"clip\":\"reach\"}");
    int mark = f->rec.control_count;
    say(f, "{\"type\":\"vmc\",\"to\":\"127.0.0.1:39539\"}");
    json_t *error = last_control(f, mark);
    assert_string_equal(field(error, "code"), "forbidden");
    assert_string_equal(field(error, "message"),
                        "VMC output is off on this server: its config key vmc_targets is empty");
    session_vmc vmc = {&vmc_rec_ops, allowed_targets, 2};
    session_set_vmc(&f->ss, &vmc);
    mark = f->rec.control_count;
    say(f, "{\"type\":\"vmc\",\"to\":\"127.0.0.2:39539\"}");
    error = last_control(f, mark);
    assert_string_equal(field(error, "code"), "forbidden");
    assert_non_null(strstr(field(error, "message"), "'127.0.0.2:39539' is not in the server's vmc_targets"));
    mark = f->rec.control_count;
    say(f, "{\"type\":\"vmc\",\"to\":\"127.0.0.1:39539\"}"); /* allowed, not humanoid */
    error = last_control(f, mark);
    assert_string_equal(field(error, "code"), "bad_argument");
    if (!strstr(field(error, "message"), "vmc: the clip is not humanoid: required bones missing: "))
        fail_msg("%s", field(error, "message"));
    assert_int_equal(vmc_rec.opens, 0);
    mark = f->rec.control_count;
    say(f, "{\"type\":\"vmc\",\"to\":7}");
    assert_non_null(strstr(field(last_control(f, mark), "message"), "$.to: must be \"HOST:PORT\""));
}

/* Mirroring: one bundle per frame at the subscription's fps, after IK (the
 * browser's frame and the VMC frame are one pose), paused poses thinned to
 * the fps, stopped by to:null, by a new subscribe and by a replaced clip. */
static void test_vmc_mirror(void **state)
{
    fixture *f = *state;
    memset(&vmc_rec, 0, sizeof vmc_rec);
    if (!publish_walk(f)) {
        skip();
        return;
    }
    session_vmc vmc = {&vmc_rec_ops, allowed_targets, 2};
    session_set_vmc(&f->ss, &vmc);
    say(f, "{\"type\":\"subscribe\",\"clip\":\"walk\",\"fps\":30}");
    int mark = f->rec.control_count;
    say(f, "{\"type\":\"vmc\",\"to\":\"[::1]:39540\"}");
    json_t *ack = last_control(f, mark);
    assert_string_equal(field(ack, "of"), "vmc");
    assert_string_equal(field(ack, "to"), "[::1]:39540");
    assert_int_equal(json_integer_value(json_object_get(ack, "bones")), 25);
    assert_true(json_number_value(json_object_get(ack, "fps")) == 30);
    assert_string_equal(vmc_rec.target, "[::1]:39540");
    for (int i = 0; i < 10; i++)
        tick(f, i ? 1.0 / 30 : 0);
    assert_int_equal(vmc_rec.sends, 10);
    assert_true(fabs(vmc_rec.last_time - 9.0 / 30) < 1e-9);
    assert_string_equal(vmc_rec.last.bones[0].name, "Hips");

    /* IK on top: the VMC frame is the streamed (post-IK) pose */
    say(f, "{\"type\":\"ik\",\"start\":\"LeftArm\",\"end\":\"LeftHand\",\"target\":[12,20,8]}");
    tick(f, 1.0 / 30);
    json_t *frame = last_frame(f);
    assert_non_null(json_object_get(frame, "ik"));
    json_t *positions = json_object_get(frame, "positions"), *orientations = json_object_get(frame, "orientations");
    size_t joints = json_array_size(positions);
    double *p = malloc(joints * 3 * sizeof *p), *q = malloc(joints * 4 * sizeof *q);
    for (size_t j = 0; j < joints; j++) {
        for (int k = 0; k < 3; k++)
            p[3 * j + k] = json_number_value(json_array_get(json_array_get(positions, j), k));
        for (int k = 0; k < 4; k++)
            q[4 * j + k] = json_number_value(json_array_get(json_array_get(orientations, j), k));
    }
    json_decref(frame);
    vmc_frame expected;
    vmc_pose_frame(f->ss.vmc_plan, p, q, &expected);
    free(p);
    free(q);
    double worst = 0;
    for (int i = 0; i < expected.bone_count; i++)
        for (int k = 0; k < 4; k++)
            worst = fmax(worst, fabs(expected.bones[i].rotation[k] - vmc_rec.last.bones[i].rotation[k]));
    assert_true(worst < 1e-4); /* the JSON frame's 7 digits */
    int arm = -1;
    for (int i = 0; i < expected.bone_count; i++)
        if (expected.bones[i].bone == HUMANOID_LEFT_UPPER_ARM)
            arm = i;
    assert_true(arm >= 0);
    say(f, "{\"type\":\"ik_clear\"}");
    tick(f, 1.0 / 30);
    double moved = 0;
    for (int k = 0; k < 4; k++)
        moved = fmax(moved, fabs(expected.bones[arm].rotation[k] - vmc_rec.last.bones[arm].rotation[k]));
    assert_true(moved > 0.01); /* without IK the upper arm is elsewhere */

    /* paused: a burst of IK poses within one frame time sends one bundle */
    say(f, "{\"type\":\"pause\"}");
    f->now += 1.0;
    int sends = vmc_rec.sends;
    for (int i = 0; i < 5; i++) {
        say(f, "{\"type\":\"ik\",\"start\":\"LeftArm\",\"end\":\"LeftHand\",\"target\":[12,20,8]}");
        f->now += 0.005;
    }
    assert_int_equal(vmc_rec.sends, sends + 1);
    say(f, "{\"type\":\"resume\"}");

    /* to:null stops; a new vmc, then a new subscribe, stops again */
    mark = f->rec.control_count;
    say(f, "{\"type\":\"vmc\",\"to\":null}");
    ack = last_control(f, mark);
    assert_string_equal(field(ack, "of"), "vmc");
    assert_true(json_is_null(json_object_get(ack, "to")));
    assert_int_equal(vmc_rec.closes, 1);
    sends = vmc_rec.sends;
    tick(f, 1.0 / 30);
    assert_int_equal(vmc_rec.sends, sends);
    say(f, "{\"type\":\"vmc\",\"to\":\"127.0.0.1:39539\",\"metres_per_unit\":0.0254}");
    assert_true(json_number_value(json_object_get(last_control(f, mark), "metres_per_unit")) == 0.0254);
    assert_int_equal(vmc_rec.opens, 2);
    say(f, "{\"type\":\"subscribe\",\"clip\":\"walk\",\"fps\":30}");
    assert_int_equal(vmc_rec.closes, 2);
    assert_null(f->ss.vmc_sink);

    /* the clip replaced by one that is not humanoid: said once, mirror off */
    say(f, "{\"type\":\"vmc\",\"to\":\"127.0.0.1:39539\"}");
    tick(f, 0);
    store_entry_release(support_publish(f->clips, "walk", support_reach_bvh));
    mark = f->rec.control_count;
    tick(f, 1.0 / 30);
    assert_non_null(strstr(field(last_control(f, mark), "message"),
                           "vmc is off: the clip was replaced: the clip is not humanoid"));
    assert_int_equal(vmc_rec.closes, 3);
    assert_null(f->ss.vmc_sink);
    assert_null(f->ss.vmc_plan);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_hello_subscribe_frames, setup, teardown),
        cmocka_unit_test_setup_teardown(test_replaced_clip_rebinds_everything, setup, teardown),
        cmocka_unit_test_setup_teardown(test_follows_the_store_generation, setup, teardown),
        cmocka_unit_test_setup_teardown(test_ik_is_post_ik, setup, teardown),
        cmocka_unit_test_setup_teardown(test_seek_acks_report_the_state, setup, teardown),
        cmocka_unit_test_setup_teardown(test_end_follows_the_last_frame, setup, teardown),
        cmocka_unit_test_setup_teardown(test_table_rules_and_formats, setup, teardown),
        cmocka_unit_test_setup_teardown(test_vmc_refusals, setup, teardown),
        cmocka_unit_test_setup_teardown(test_vmc_mirror, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
