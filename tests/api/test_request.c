/* test_request.c - the one decoder (api/request.c): queries, POST /ik
 * bodies and stream messages into structs, strict, with JSON paths. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <string.h>

#include "api/request.h"

/* Decode a stream message expecting failure; returns the message. */
static const char *message_error(const char *text, api_code code)
{
    static api_error err;
    memset(&err, 0, sizeof err);
    api_message m;
    int rc = api_decode_message(text, strlen(text), &m, &err);
    if (rc != (int)code)
        fail_msg("%s: code %d (%s), want %s", text, rc, err.message, api_code_name(code));
    return err.message;
}

static void test_messages_decode_with_defaults(void **state)
{
    (void)state;
    api_message m;
    api_error err = {0};
    const char *text = "{\"type\":\"subscribe\",\"clip\":\"walk\"}";
    assert_int_equal(api_decode_message(text, strlen(text), &m, &err), API_OK);
    assert_int_equal(m.type, MSG_SUBSCRIBE);
    assert_string_equal(m.as.subscribe.clip, "walk");
    assert_false(m.as.subscribe.has_fps);
    assert_true(m.as.subscribe.loop);
    assert_false(m.as.subscribe.live);
    assert_false(m.as.subscribe.binary);
    assert_int_equal(m.as.subscribe.binary_version, 2);
    assert_true(m.as.subscribe.speed == 1.0);

    text = "{\"type\":\"subscribe\",\"clip\":\"w\",\"format\":\"binary\",\"binary_version\":1,"
           "\"fps\":60,\"from\":-2,\"loop\":false}";
    assert_int_equal(api_decode_message(text, strlen(text), &m, &err), API_OK);
    assert_true(m.as.subscribe.binary && m.as.subscribe.binary_version == 1);
    assert_true(m.as.subscribe.has_fps && m.as.subscribe.fps == 60);
    assert_true(m.as.subscribe.from == -2 && !m.as.subscribe.loop);

    text = "{\"type\":\"seek\",\"frame\":200}";
    assert_int_equal(api_decode_message(text, strlen(text), &m, &err), API_OK);
    assert_true(m.as.seek.by_frame && m.as.seek.frame == 200);
    text = "{\"type\":\"speed\",\"value\":-1.5}";
    assert_int_equal(api_decode_message(text, strlen(text), &m, &err), API_OK);
    assert_true(m.as.speed == -1.5);

    text = "{\"type\":\"ik\",\"start\":\"A\",\"end\":\"B\",\"target\":[1,2,3],\"space\":\"root\","
           "\"solver\":\"fabrik\",\"iterations\":50,\"limits\":[{\"joint\":\"A\",\"max_angle\":30},"
           "{\"joint\":\"B\",\"euler_min\":[-10,-20,-30],\"euler_max\":[10,20,30]}]}";
    assert_int_equal(api_decode_message(text, strlen(text), &m, &err), API_OK);
    const ik_goal *g = &m.as.ik;
    assert_string_equal(g->start, "A");
    assert_string_equal(g->end, "B");
    assert_int_equal(g->space, IK_SPACE_ROOT);
    assert_int_equal(g->options.solver, IK_FABRIK);
    assert_int_equal(g->options.max_iterations, 50);
    assert_int_equal(g->limit_count, 2);
    assert_int_equal(g->limits_mode, IK_LIMITS_EXPLICIT);
    assert_true(g->limits[0].max_angle_deg == 30 && !g->limits[0].has_euler_range);
    assert_true(g->limits[1].has_euler_range && g->limits[1].euler_max_deg[2] == 30);

    /* limits: absent means human; "human", "none"; an empty array is explicit */
    static const struct { const char *limits; ik_limits_mode mode; } modes[] = {
        {"", IK_LIMITS_HUMAN}, {",\"limits\":\"human\"", IK_LIMITS_HUMAN},
        {",\"limits\":\"none\"", IK_LIMITS_NONE}, {",\"limits\":[]", IK_LIMITS_EXPLICIT},
    };
    for (size_t i = 0; i < sizeof modes / sizeof modes[0]; i++) {
        char body[256];
        snprintf(body, sizeof body, "{\"type\":\"ik\",\"start\":\"A\",\"end\":\"B\","
                 "\"target\":[1,2,3]%s}", modes[i].limits);
        assert_int_equal(api_decode_message(body, strlen(body), &m, &err), API_OK);
        assert_int_equal(m.as.ik.limits_mode, modes[i].mode);
        assert_int_equal(m.as.ik.limit_count, 0);
    }
}

static void test_limits_modes_are_strict(void **state)
{
    (void)state;
    static const char *const bad_limits[] = {"\"Human\"", "\"explicit\"", "\"\"", "true", "3",
                                             "{}", "\"none \""};
    for (size_t i = 0; i < sizeof bad_limits / sizeof bad_limits[0]; i++) {
        char body[256];
        snprintf(body, sizeof body, "{\"type\":\"ik\",\"start\":\"A\",\"end\":\"B\","
                 "\"target\":[1,2,3],\"limits\":%s}", bad_limits[i]);
        const char *message = message_error(body, API_E_BAD_ARGUMENT);
        const char *prefix = "$.limits: must be \"human\", \"none\" or an array";
        if (strncmp(message, prefix, strlen(prefix)) != 0)
            fail_msg("%s: %s", body, message);
    }
    /* the same decoder for POST /ik */
    const char *body = "{\"clip\":\"c\",\"rest\":true,\"start\":\"A\",\"end\":\"B\","
                       "\"target\":[1,2,3],\"limits\":\"none\"}";
    ik_http_request request;
    api_error err = {0};
    assert_int_equal(api_decode_ik(body, strlen(body), &request, &err), API_OK);
    assert_int_equal(request.ik.goal.limits_mode, IK_LIMITS_NONE);
    api_ik_http_request_fini(&request);
}

static void test_messages_are_strict_with_paths(void **state)
{
    (void)state;
    assert_string_equal(message_error("{\"type\":\"ik_clear\",\"pad\":1}", API_E_BAD_ARGUMENT),
                        "$.pad: unknown field");
    assert_string_equal(message_error("{\"type\":\"ik\",\"start\":\"A\",\"end\":\"B\",\"target\":[1,2,3],"
                                      "\"limits\":[{\"joint\":\"A\",\"max_angle\":\"x\"}]}",
                                      API_E_BAD_ARGUMENT),
                        "$.limits[0].max_angle: must be a positive number of degrees (at most 360)");
    assert_string_equal(message_error("{\"type\":\"ik\",\"start\":\"A\",\"end\":\"B\",\"target\":[1,2,3],"
                                      "\"limits\":[{\"joint\":\"A\",\"euler_min\":[1,2,3]}]}",
                                      API_E_BAD_ARGUMENT),
                        "$.limits[0]: needs both euler_min and euler_max as [a, b, c] degrees");
    assert_string_equal(message_error("{\"type\":\"ik\",\"start\":\"A\",\"end\":\"B\",\"target\":[1,2,3],"
                                      "\"limits\":[{\"joint\":\"A\",\"max_angle\":5,\"x\":1}]}",
                                      API_E_BAD_ARGUMENT),
                        "$.limits[0].x: unknown field");
    assert_string_equal(message_error("{\"type\":\"ik\",\"start\":\"A\",\"end\":\"B\"}",
                                      API_E_BAD_ARGUMENT),
                        "$.target: must be [x, y, z] of finite numbers");
    assert_string_equal(message_error("{\"type\":\"seek\",\"t\":1,\"frame\":2}", API_E_BAD_ARGUMENT),
                        "$: seek needs \"t\": seconds, or \"frame\": a frame number (one of them)");
    assert_string_equal(message_error("{\"type\":\"subscribe\",\"clip\":\"w\",\"binary_version\":1}",
                                      API_E_BAD_ARGUMENT),
                        "$.binary_version: applies to \"format\": \"binary\" only");
    assert_string_equal(message_error("{\"type\":\"dance\"}", API_E_BAD_ARGUMENT),
                        "$.type: unknown message type 'dance'");
    message_error("{\"type\":\"subscribe\",\"clip\":\"w\",\"fps\":241}", API_E_BAD_ARGUMENT);
    message_error("{\"type\":\"speed\"}", API_E_BAD_ARGUMENT);
    message_error("[1,2]", API_E_BAD_ARGUMENT);
    message_error("{\"type\":\"ping\",\"type\":\"ping\"}", API_E_BAD_JSON); /* duplicates */
    api_error err = {0};
    api_message m;
    assert_int_equal(api_decode_message("{\n\"type\": oops}", 15, &m, &err), API_E_BAD_JSON);
    assert_int_equal(err.line, 2);
}

static void test_ik_body(void **state)
{
    (void)state;
    ik_http_request r;
    api_error err = {0};
    const char *body = "{\"clip\":\"walk\",\"channels\":[1,2,3.5],\"start\":\"A\",\"end\":\"B\","
                       "\"target\":[0,1,2],\"tolerance\":0.5}";
    assert_int_equal(api_decode_ik(body, strlen(body), &r, &err), API_OK);
    assert_string_equal(r.clip, "walk");
    assert_int_equal(r.ik.source, IK_POSE_CHANNELS);
    assert_int_equal(r.channel_count, 3);
    assert_true(r.ik.channels == r.channels && r.channels[2] == 3.5);
    assert_true(r.ik.goal.options.tolerance == 0.5);
    api_ik_http_request_fini(&r);

    body = "{\"clip\":\"walk\",\"start\":\"A\",\"end\":\"B\",\"target\":[0,1,2]}";
    assert_int_equal(api_decode_ik(body, strlen(body), &r, &err), API_OK);
    assert_int_equal(r.ik.source, IK_POSE_FRAME);
    assert_int_equal(r.ik.frame, -1); /* no pose given: the handler picks frame 0 or rest */
    api_ik_http_request_fini(&r);

    static const struct {
        const char *body;
        const char *message;
    } bad[] = {
        {"{\"clip\":\"w\",\"start\":\"A\",\"end\":\"B\",\"target\":[0,1,2],\"frame\":1,\"rest\":true}",
         "$: give at most one of \"frame\", \"t\", \"rest\" and \"channels\""},
        {"{\"clip\":\"w\",\"start\":\"A\",\"end\":\"B\",\"target\":[0,1,2],\"loop\":true}",
         "$.loop: applies to \"t\" only"},
        {"{\"clip\":\"w\",\"start\":\"A\",\"end\":\"B\",\"target\":[0,1,2],\"channels\":[1,\"x\"]}",
         "$.channels[1]: must be a finite number"},
        {"{\"clip\":\"w\",\"start\":\"A\",\"end\":\"B\",\"target\":[0,1,2],\"space\":\"hips\"}",
         "$.space: must be \"world\" or \"root\""},
        {"{\"clip\":7}", "$.clip: must be a clip id string"},
        {"{\"clip\":\"w\",\"start\":\"A\",\"end\":\"B\",\"target\":[0,1,2],\"frobnicate\":1}",
         "$.frobnicate: unknown field"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        api_error e = {0};
        assert_int_equal(api_decode_ik(bad[i].body, strlen(bad[i].body), &r, &e), API_E_BAD_ARGUMENT);
        assert_string_equal(e.message, bad[i].message);
        assert_null(r.channels); /* nothing to free after a failure */
    }
}

static void test_queries(void **state)
{
    (void)state;
    frames_request f;
    api_error err = {0};
    api_param p1[] = {{"from", "2"}, {"step", "3"}};
    api_query q = {p1, 2};
    assert_int_equal(api_decode_frames(&q, &f, &err), API_OK);
    assert_true(f.from == 2 && f.to == -1 && f.step == 3);
    static const struct {
        api_param param;
        const char *message;
    } bad[] = {
        {{"step", "0"}, "?step: must be a whole number >= 1"},
        {{"from", "-1"}, "?from: must be a whole number >= 0"},
        {{"from", "+1"}, "?from: must be a whole number >= 0"},
        {{"to", ""}, "?to: must be a whole number >= 0"},
        {{"to", NULL}, "?to: must be a whole number >= 0"},
        {{"form", "1"}, "?form: unknown parameter"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        api_error e = {0};
        api_query one = {&bad[i].param, 1};
        assert_int_equal(api_decode_frames(&one, &f, &e), API_E_BAD_ARGUMENT);
        assert_string_equal(e.message, bad[i].message);
    }
    api_param below[] = {{"from", "3"}, {"to", "1"}};
    api_query qb = {below, 2};
    assert_int_equal(api_decode_frames(&qb, &f, &err), API_E_BAD_ARGUMENT);

    pose_request p;
    api_param t[] = {{"t", "1.25"}, {"loop", "true"}};
    api_query qt = {t, 2};
    api_error e2 = {0};
    assert_int_equal(api_decode_pose(&qt, &p, &e2), API_OK);
    assert_true(p.t == 1.25 && p.loop);
    api_param nan[] = {{"t", "nan"}};
    api_query qn = {nan, 1};
    assert_int_equal(api_decode_pose(&qn, &p, &e2), API_E_BAD_ARGUMENT);
    api_query none = {NULL, 0};
    api_error e3 = {0};
    assert_int_equal(api_decode_pose(&none, &p, &e3), API_E_BAD_ARGUMENT);
    assert_string_equal(e3.message, "?t: must be a finite number of seconds, for example ?t=1.25");
    api_param extra[] = {{"verbose", "1"}};
    api_query qe = {extra, 1};
    api_error e4 = {0};
    assert_int_equal(api_decode_no_params(&qe, &e4), API_E_BAD_ARGUMENT);
    assert_string_equal(e4.message, "?verbose: unknown parameter (this route takes none)");
}

static void test_vmc_message(void **state)
{
    (void)state;
    api_message m;
    api_error err = {0};
    const char *text = "{\"type\":\"vmc\",\"to\":\"127.0.0.1:39539\"}";
    assert_int_equal(api_decode_message(text, strlen(text), &m, &err), API_OK);
    assert_int_equal(m.type, MSG_VMC);
    assert_false(m.as.vmc.stop);
    assert_string_equal(m.as.vmc.to, "127.0.0.1:39539");
    assert_true(m.as.vmc.metres_per_unit == 0);
    text = "{\"type\":\"vmc\",\"to\":null}";
    assert_int_equal(api_decode_message(text, strlen(text), &m, &err), API_OK);
    assert_true(m.as.vmc.stop);
    text = "{\"type\":\"vmc\",\"to\":\"h:1\",\"metres_per_unit\":0.01}";
    assert_int_equal(api_decode_message(text, strlen(text), &m, &err), API_OK);
    assert_true(m.as.vmc.metres_per_unit == 0.01);
    assert_string_equal(api_message_type_name(MSG_VMC), "vmc");
    assert_non_null(strstr(message_error("{\"type\":\"vmc\"}", API_E_BAD_ARGUMENT),
                           "$.to: must be \"HOST:PORT\""));
    assert_non_null(strstr(message_error("{\"type\":\"vmc\",\"to\":\"\"}", API_E_BAD_ARGUMENT),
                           "$.to: must be"));
    assert_string_equal(message_error("{\"type\":\"vmc\",\"to\":\"a:1\",\"fps\":3}", API_E_BAD_ARGUMENT),
                        "$.fps: unknown field");
    assert_string_equal(message_error("{\"type\":\"vmc\",\"to\":\"a:1\",\"metres_per_unit\":-1}",
                                      API_E_BAD_ARGUMENT),
                        "$.metres_per_unit: must be a number of metres per clip unit in (0, 1000]");
    assert_string_equal(message_error("{\"type\":\"vmc\",\"to\":null,\"metres_per_unit\":1}",
                                      API_E_BAD_ARGUMENT),
                        "$.metres_per_unit: applies when \"to\" names a destination");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_messages_decode_with_defaults),
        cmocka_unit_test(test_messages_are_strict_with_paths),
        cmocka_unit_test(test_limits_modes_are_strict),
        cmocka_unit_test(test_ik_body),
        cmocka_unit_test(test_queries),
        cmocka_unit_test(test_vmc_message),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
