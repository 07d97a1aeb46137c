/* test_handlers.c - every HTTP handler on in-memory requests and a real
 * store, without a socket (server/handlers.c). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <jansson.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api/wire.h"
#include "server/files.h"
#include "server/handlers.h"
#include "support.h"

typedef struct {
    config cfg;
    store *clips;
    metrics stats;
    pthread_mutex_t lock;
    handler_context ctx;
    char dir[64];
} fixture;

static int setup(void **state)
{
    fixture *f = calloc(1, sizeof *f);
    config_defaults(&f->cfg);
    snprintf(f->dir, sizeof f->dir, "/tmp/bvhd-handlers-XXXXXX");
    assert_non_null(mkdtemp(f->dir));
    snprintf(f->cfg.clips_dir, sizeof f->cfg.clips_dir, "%s", f->dir);
    snprintf(f->cfg.admin_token, sizeof f->cfg.admin_token, "secret");
    f->cfg.max_frames_per_request = 3;
    f->clips = store_new(7);
    metrics_init(&f->stats);
    pthread_mutex_init(&f->lock, NULL);
    f->ctx = (handler_context){.cfg = &f->cfg, .clips = f->clips, .stats = &f->stats,
                               .ws_port = 8081, .upload_lock = &f->lock, .etag_nonce = 0xabc};
    store_entry_release(support_publish(f->clips, "reach", support_reach_bvh));
    *state = f;
    return 0;
}

static int teardown(void **state)
{
    fixture *f = *state;
    store_free(f->clips);
    pthread_mutex_destroy(&f->lock);
    char command[128];
    snprintf(command, sizeof command, "rm -rf %s", f->dir);
    assert_int_equal(system(command), 0);
    free(f);
    return 0;
}

/* Run `handler` on a GET of `id` (params[0]) with an optional second
 * capture and query; the caller finishes the response. */
static http_response run(fixture *f, http_handler handler, const char *method, const char *id,
                         const char *second, const api_param *params, int count)
{
    http_request request = {.method = method, .params = {id, second}, .query = {params, count}};
    http_response response;
    http_response_init(&response);
    handler(&f->ctx, &request, &response);
    return response;
}

/* The response's body text, whatever its form (a new string). */
static char *body_text(const http_response *r)
{
    if (r->json)
        return json_dumps(r->json, JSON_COMPACT);
    const char *bytes = r->bytes ? r->bytes : r->shared;
    if (bytes == NULL)
        return strdup("");
    char *copy = malloc(r->length + 1);
    memcpy(copy, bytes, r->length);
    copy[r->length] = '\0';
    return copy;
}

static void expect_error(http_response *r, api_code code, const char *message_part)
{
    if (r->code != code)
        fail_msg("code %s (%s), want %s", api_code_name(r->code), r->error.message, api_code_name(code));
    if (message_part && strstr(r->error.message, message_part) == NULL)
        fail_msg("message '%s' does not contain '%s'", r->error.message, message_part);
    http_response_fini(r);
    http_response_init(r);
}

static void test_clips_and_clip(void **state)
{
    fixture *f = *state;
    http_response r = run(f, h_clips, "GET", NULL, NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    json_t *clips = json_object_get(r.json, "clips");
    assert_int_equal(json_array_size(clips), 1);
    assert_string_equal(json_string_value(json_object_get(json_array_get(clips, 0), "id")), "reach");
    assert_true(json_is_true(json_object_get(r.json, "uploads")));
    assert_int_equal(json_integer_value(json_object_get(json_object_get(r.json, "stream"), "port")), 8081);
    http_response_fini(&r);

    r = run(f, h_clip, "GET", "reach", NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_int_equal(json_integer_value(json_object_get(r.json, "frames")), 4);
    char etag[64];
    snprintf(etag, sizeof etag, "%s", r.etag);
    assert_true(strlen(etag) > 4);
    http_response_fini(&r);
    http_request again = {.method = "GET", .params = {"reach"}, .if_none_match = etag};
    http_response not_modified;
    http_response_init(&not_modified);
    h_clip(&f->ctx, &again, &not_modified);
    assert_int_equal(not_modified.code, API_NOT_MODIFIED);
    assert_null(not_modified.json);
    http_response_fini(&not_modified);

    r = run(f, h_clip, "GET", "ghost", NULL, NULL, 0);
    expect_error(&r, API_E_NOT_FOUND, "no clip 'ghost'");
    r = run(f, h_clip, "GET", "../x", NULL, NULL, 0);
    expect_error(&r, API_E_NOT_FOUND, NULL);
    api_param junk = {"x", "1"};
    r = run(f, h_clips, "GET", NULL, NULL, &junk, 1);
    expect_error(&r, API_E_BAD_ARGUMENT, "?x: unknown parameter");
}

/* GET /clips/{id}.glb: the clip as GLB (header, JSON chunk naming every
 * joint, the BIN chunk), its ETag; a clip whose own id ends in .glb wins. */
static void test_clip_glb(void **state)
{
    fixture *f = *state;
    http_response r = run(f, h_clip, "GET", "reach.glb", NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_string_equal(r.content_type, "model/gltf-binary");
    assert_non_null(r.bytes);
    const unsigned char *b = (const unsigned char *)r.bytes;
    assert_true(r.length > 28);
    assert_memory_equal(b, "glTF", 4);
    uint32_t version = b[4] | b[5] << 8, total = b[8] | b[9] << 8 | (uint32_t)b[10] << 16;
    uint32_t json_length = b[12] | b[13] << 8 | (uint32_t)b[14] << 16;
    assert_int_equal(version, 2);
    assert_int_equal(total, r.length);
    assert_int_equal(json_length % 4, 0);
    assert_memory_equal(b + 16, "JSON", 4);
    assert_memory_equal(b + 20 + json_length + 4, "BIN", 4);
    json_error_t jerr;
    json_t *doc = json_loadb((const char *)b + 20, json_length, 0, &jerr);
    assert_non_null(doc);
    json_t *nodes = json_object_get(doc, "nodes");
    assert_int_equal(json_array_size(nodes), 8); /* 6 joints and 2 End Sites */
    assert_string_equal(json_string_value(json_object_get(json_array_get(nodes, 0), "name")),
                        "Pelvis");
    json_t *channels = json_object_get(json_array_get(json_object_get(doc, "animations"), 0),
                                       "channels");
    assert_int_equal(json_array_size(channels), 6 + 1); /* 6 rotations, the root's translation */
    json_decref(doc);
    assert_string_equal(r.headers[0].name, "Content-Disposition");
    assert_non_null(strstr(r.headers[0].value, "reach.glb"));
    char etag[64];
    snprintf(etag, sizeof etag, "%s", r.etag);
    assert_non_null(strstr(etag, "-glb"));
    http_response_fini(&r);

    http_request again = {.method = "GET", .params = {"reach.glb"}, .if_none_match = etag};
    http_response_init(&r);
    h_clip(&f->ctx, &again, &r);
    assert_int_equal(r.code, API_NOT_MODIFIED);
    http_response_fini(&r);

    r = run(f, h_clip, "GET", "nope.glb", NULL, NULL, 0);
    expect_error(&r, API_E_NOT_FOUND, "no clip 'nope.glb' nor 'nope'");
    r = run(f, h_clip, "GET", ".glb", NULL, NULL, 0);
    expect_error(&r, API_E_NOT_FOUND, NULL);

    store_entry_release(support_publish(f->clips, "reach.glb", support_tiny_bvh));
    r = run(f, h_clip, "GET", "reach.glb", NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_non_null(r.json); /* the clip "reach.glb"'s info, not an export */
    assert_string_equal(json_string_value(json_object_get(r.json, "name")), "reach.glb");
    http_response_fini(&r);
}

static void test_frames_and_frame(void **state)
{
    fixture *f = *state;
    http_response r = run(f, h_frame, "GET", "reach", "2", NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_non_null(r.shared);
    assert_non_null(r.shared_owner); /* the response holds the entry */
    char *text = body_text(&r);
    json_t *frame = json_loads(text, 0, NULL);
    assert_int_equal(json_integer_value(json_object_get(frame, "frame")), 2);
    assert_int_equal(json_array_size(json_object_get(frame, "positions")), 8);
    json_decref(frame);
    free(text);
    http_response_fini(&r);
    for (const char *bad = "4x"; bad; bad = strcmp(bad, "4x") == 0 ? "4" : strcmp(bad, "4") == 0 ? "-1" : NULL) {
        r = run(f, h_frame, "GET", "reach", bad, NULL, 0);
        expect_error(&r, API_E_NOT_FOUND, "frames 0 to 3");
    }

    api_param range[] = {{"from", "1"}, {"step", "2"}};
    r = run(f, h_frames, "GET", "reach", NULL, range, 2);
    assert_int_equal(r.code, API_OK);
    text = body_text(&r);
    json_t *document = json_loads(text, 0, NULL);
    json_t *list = json_object_get(document, "frames");
    assert_int_equal(json_array_size(list), 2);
    assert_int_equal(json_integer_value(json_object_get(json_array_get(list, 1), "frame")), 3);
    json_decref(document);
    free(text);
    http_response_fini(&r);
    /* 4 frames over the limit of 3: limit, 422 like an upload's */
    r = run(f, h_frames, "GET", "reach", NULL, NULL, 0);
    assert_int_equal(api_code_status(r.code), 422);
    expect_error(&r, API_E_LIMIT, "over the limit of 3");
    api_param past[] = {{"to", "5"}};
    r = run(f, h_frames, "GET", "reach", NULL, past, 1);
    expect_error(&r, API_E_BAD_ARGUMENT, "0 <= from <= to <= 4");

    http_request binary = {.method = "GET", .params = {"reach"}, .query = {range, 2},
                           .accept = "application/octet-stream"};
    http_response b;
    http_response_init(&b);
    h_frames(&f->ctx, &binary, &b);
    assert_int_equal(b.code, API_OK);
    assert_int_equal(b.length, 32 + 2 * 8 * 12);
    assert_memory_equal(b.bytes, "BVHF", 4);
    assert_string_equal(b.content_type, "application/octet-stream");
    http_response_fini(&b);
}

static void test_pose_rest_bvh(void **state)
{
    fixture *f = *state;
    api_param t[] = {{"t", "0.375"}};
    http_response r = run(f, h_pose, "GET", "reach", NULL, t, 1);
    assert_int_equal(r.code, API_OK);
    assert_true(fabs(json_real_value(json_object_get(r.json, "time")) - 0.375) < 1e-12);
    http_response_fini(&r);
    api_param nan[] = {{"t", "x"}};
    r = run(f, h_pose, "GET", "reach", NULL, nan, 1);
    expect_error(&r, API_E_BAD_ARGUMENT, "?t:");

    r = run(f, h_rest, "GET", "reach", NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_int_equal(json_integer_value(json_object_get(r.json, "frame")), -1);
    http_response_fini(&r);

    r = run(f, h_bvh, "GET", "reach", NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_int_equal(r.header_count, 1);
    assert_string_equal(r.headers[0].name, "Content-Disposition");
    assert_non_null(strstr(r.headers[0].value, "reach.bvh"));
    char *text = body_text(&r);
    assert_int_equal(strncmp(text, "HIERARCHY", 9), 0);
    free(text);
    http_response_fini(&r);
}

static void test_put_and_delete(void **state)
{
    fixture *f = *state;
    http_request put = {.method = "PUT", .params = {"fresh"}, .body = support_tiny_bvh,
                        .body_length = strlen(support_tiny_bvh)};
    http_response r;
    http_response_init(&r);
    h_clip(&f->ctx, &put, &r);
    expect_error(&r, API_E_UNAUTHORIZED, "missing 'Authorization: Bearer TOKEN'");
    put.authorization = "Bearer wrong";
    h_clip(&f->ctx, &put, &r);
    assert_string_equal(r.headers[0].name, "WWW-Authenticate");
    assert_string_equal(r.headers[0].value, "Bearer");
    expect_error(&r, API_E_UNAUTHORIZED, "not the admin token");
    /* who may write is checked first, before the query */
    api_param junk = {"x", "1"};
    put.query = (api_query){&junk, 1};
    h_clip(&f->ctx, &put, &r);
    expect_error(&r, API_E_UNAUTHORIZED, NULL);
    put.authorization = "bearer secret";
    h_clip(&f->ctx, &put, &r);
    expect_error(&r, API_E_BAD_ARGUMENT, "?x: unknown parameter");
    put.query = (api_query){NULL, 0};
    h_clip(&f->ctx, &put, &r);
    assert_int_equal(r.code, API_CREATED);
    assert_int_equal(json_integer_value(json_object_get(r.json, "frames")), 2);
    http_response_fini(&r);
    http_response_init(&r);
    char path[128];
    snprintf(path, sizeof path, "%s/fresh.bvh", f->dir);
    struct stat st;
    assert_int_equal(stat(path, &st), 0);
    assert_int_equal(store_count(f->clips), 2);

    /* a body that does not parse: 422 with the line; nothing changes */
    put.body = "HIERARCHY\nROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Wrotation\n";
    put.body_length = strlen(put.body);
    h_clip(&f->ctx, &put, &r);
    assert_int_equal(r.error.line, 5);
    expect_error(&r, API_E_SYNTAX, "line 5");
    /* over max_joints: limit, the same 422 as a frame range over its limit */
    f->cfg.max_joints = 2;
    put.body = support_tiny_bvh;
    put.body_length = strlen(support_tiny_bvh);
    h_clip(&f->ctx, &put, &r);
    assert_int_equal(api_code_status(r.code), 422);
    expect_error(&r, API_E_LIMIT, NULL);
    f->cfg.max_joints = 1024;
    put.params[0] = ".hidden";
    h_clip(&f->ctx, &put, &r);
    expect_error(&r, API_E_BAD_ARGUMENT, "must be 1-128 characters");

    http_request del = {.method = "DELETE", .params = {"fresh"}, .authorization = "Bearer secret"};
    h_clip(&f->ctx, &del, &r);
    assert_int_equal(r.code, API_NO_CONTENT);
    http_response_fini(&r);
    http_response_init(&r);
    assert_int_not_equal(stat(path, &st), 0);
    h_clip(&f->ctx, &del, &r);
    expect_error(&r, API_E_NOT_FOUND, "no clip 'fresh'");

    f->cfg.admin_token[0] = '\0';
    h_clip(&f->ctx, &del, &r);
    expect_error(&r, API_E_FORBIDDEN, "no admin_token");
    snprintf(f->cfg.admin_token, sizeof f->cfg.admin_token, "secret");
}

/* store_publish failing (out of memory growing the id map) must not answer
 * 201: the 17th clip needs the map to grow from 16 slots. */
static void test_put_when_publishing_fails(void **state)
{
    fixture *f = *state;
    char id[16];
    for (int i = 0; store_count(f->clips) < 16; i++) {
        snprintf(id, sizeof id, "c%02d", i);
        store_entry_release(support_publish(f->clips, id, support_tiny_bvh));
    }
    http_request put = {.method = "PUT", .params = {"seventeenth"}, .body = support_tiny_bvh,
                        .body_length = strlen(support_tiny_bvh), .authorization = "Bearer secret"};
    http_response r;
    http_response_init(&r);
    /* the id map grows from 16 to 32 slots: fail that realloc */
    support_fail_realloc_of(32 * sizeof(store_entry *));
    h_clip(&f->ctx, &put, &r);
    support_fail_realloc_of(0);
    assert_int_equal(api_code_status(r.code), 503);
    expect_error(&r, API_E_NO_MEMORY, "not served");
    assert_int_equal(store_count(f->clips), 16);
    store_entry *missing = store_get(f->clips, "seventeenth");
    assert_null(missing);
    /* and the next try works */
    h_clip(&f->ctx, &put, &r);
    assert_int_equal(r.code, API_CREATED);
    http_response_fini(&r);
}

static void test_ik(void **state)
{
    fixture *f = *state;
    const char *body = "{\"clip\":\"reach\",\"frame\":1,\"start\":\"UpperArm\",\"end\":\"Hand_end\","
                       "\"target\":[8,16,3]}";
    http_request ik = {.method = "POST", .content_type = "application/json; charset=utf-8",
                       .body = body, .body_length = strlen(body)};
    http_response r;
    http_response_init(&r);
    h_ik(&f->ctx, &ik, &r);
    assert_int_equal(r.code, API_OK);
    /* the result is written straight to text (api_ik_result_write) */
    assert_null(r.json);
    assert_string_equal(r.content_type, "application/json");
    json_error_t jerr;
    json_t *result = json_loadb(r.bytes, r.length, 0, &jerr);
    assert_non_null(result);
    assert_true(json_is_true(json_object_get(result, "reached")));
    assert_string_equal(json_string_value(json_object_get(result, "clip")), "reach");
    assert_string_equal(json_string_value(json_object_get(result, "space")), "world");
    json_decref(result);
    http_response_fini(&r);
    http_response_init(&r);

    static const struct {
        const char *body;
        api_code code;
        const char *part;
    } bad[] = {
        {"{\"clip\":\"reach\",\"start\":\"Tail\",\"end\":\"Hand_end\",\"target\":[1,2,3]}",
         API_E_NOT_FOUND, "unknown start joint 'Tail'"},
        {"{\"clip\":\"reach\",\"start\":\"upperarm\",\"end\":\"Hand_end\",\"target\":[1,2,3]}",
         API_E_NOT_FOUND, "did you mean 'UpperArm'?"},
        {"{\"clip\":\"reach\",\"start\":\"UpperArm\",\"end\":\"Hand_end\",\"target\":[1,2,3],"
         "\"limits\":[{\"joint\":\"Elbow\",\"max_angle\":5}]}",
         API_E_NOT_FOUND, "unknown limit joint 'Elbow'"},
        {"{\"clip\":\"reach\",\"frame\":4,\"start\":\"UpperArm\",\"end\":\"Hand_end\",\"target\":[1,2,3]}",
         API_E_OUT_OF_RANGE, "no frame 4"},
        {"{\"clip\":\"ghost\",\"start\":\"UpperArm\",\"end\":\"Hand_end\",\"target\":[1,2,3]}",
         API_E_NOT_FOUND, "no clip 'ghost'"},
        {"{\"clip\":\"reach\",\"channels\":[1,2],\"start\":\"UpperArm\",\"end\":\"Hand_end\",\"target\":[1,2,3]}",
         API_E_BAD_ARGUMENT, "must be 21 numbers"},
        {"{\"clip\":", API_E_BAD_JSON, "malformed JSON at line 1"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        http_request q = {.method = "POST", .content_type = "application/json", .body = bad[i].body,
                          .body_length = strlen(bad[i].body)};
        h_ik(&f->ctx, &q, &r);
        expect_error(&r, bad[i].code, bad[i].part);
    }
    ik.content_type = "text/plain";
    h_ik(&f->ctx, &ik, &r);
    expect_error(&r, API_E_MEDIA_TYPE, "application/json");
}

/* POST one retarget request from clip `id` with `body`. */
static http_response post_retarget(fixture *f, const char *id, const char *body,
                                   const char *authorization, const char *content_type)
{
    http_request request = {.method = "POST", .params = {id}, .authorization = authorization,
                            .content_type = content_type, .body = body,
                            .body_length = strlen(body)};
    http_response response;
    http_response_init(&response);
    h_retarget(&f->ctx, &request, &response);
    return response;
}

/* The project's walk (clips/walk.bvh) at half size: every OFFSET and
 * position channel halved, as BVH text (a new string). */
static char *half_walk(bvh_clip *walk)
{
    for (int j = 0; j < walk->joint_count; j++)
        for (int k = 0; k < 3; k++)
            walk->joints[j].offset[k] *= 0.5;
    for (int f = 0; f < walk->frame_count; f++)
        for (int j = 0; j < walk->joint_count; j++)
            for (int c = 0; c < walk->joints[j].channel_count; c++)
                if (walk->joints[j].channels[c] <= BVH_ZPOSITION)
                    walk->motion[(size_t)f * walk->channel_count + walk->joints[j].channel_base + c] *= 0.5;
    char *text;
    size_t length;
    assert_int_equal(bvh_write(walk, &text, &length, NULL), 0);
    return text;
}

static void test_retarget(void **state)
{
    fixture *f = *state;
    char *walk_text;
    size_t walk_length;
    assert_int_equal(files_read_all("clips/walk.bvh", &walk_text, &walk_length), 0);
    store_entry_release(support_publish(f->clips, "walk", walk_text));
    bvh_clip *walk = support_clip(walk_text);
    char *small_text = half_walk(walk);
    store_entry_release(support_publish(f->clips, "small", small_text));

    const char *json = "application/json", *token = "Bearer secret";
    const char *body = "{\"onto\": \"small\", \"id\": \"walk_small\"}";
    http_response r = post_retarget(f, "walk", body, NULL, json);
    expect_error(&r, API_E_UNAUTHORIZED, "missing 'Authorization: Bearer TOKEN'");
    r = post_retarget(f, "walk", body, token, "text/plain");
    expect_error(&r, API_E_MEDIA_TYPE, "application/json");
    r = post_retarget(f, "walk", "{\"onto\": \"small\"}", token, json);
    expect_error(&r, API_E_BAD_ARGUMENT, "$.id: must be the new clip's id");
    r = post_retarget(f, "walk", "{\"onto\": \"small\", \"id\": \"x\", \"as\": 1}", token, json);
    expect_error(&r, API_E_BAD_ARGUMENT, "$.as: unknown field");
    r = post_retarget(f, "walk", "{\"onto\": 3, \"id\": \"x\"}", token, json);
    expect_error(&r, API_E_BAD_ARGUMENT, "$.onto: must be the target clip's id");
    r = post_retarget(f, "walk", "{\"onto\": \"small\", \"id\": \".hidden\"}", token, json);
    expect_error(&r, API_E_BAD_ARGUMENT, "clip id '.hidden' must be");
    r = post_retarget(f, "ghost", body, token, json);
    expect_error(&r, API_E_NOT_FOUND, "no clip 'ghost'");
    r = post_retarget(f, "walk", "{\"onto\": \"ghost\", \"id\": \"x\"}", token, json);
    expect_error(&r, API_E_NOT_FOUND, "no clip 'ghost'");
    r = post_retarget(f, "walk", "{\"onto\": \"reach\", \"id\": \"x\"}", token, json);
    expect_error(&r, API_E_BAD_ARGUMENT,
                 "retargeting 'walk' onto 'reach': the target is not humanoid: required bones "
                 "missing: spine, head, leftUpperLeg");
    assert_null(store_get(f->clips, "x"));

    r = post_retarget(f, "walk", body, token, json);
    assert_int_equal(r.code, API_CREATED);
    assert_int_equal(json_integer_value(json_object_get(r.json, "frames")), walk->frame_count);
    http_response_fini(&r);
    /* published, and saved in clips_dir */
    store_entry *made = store_get(f->clips, "walk_small");
    assert_non_null(made);
    char path[128];
    snprintf(path, sizeof path, "%s/walk_small.bvh", f->dir);
    char *saved;
    size_t saved_length;
    assert_int_equal(files_read_all(path, &saved, &saved_length), 0);
    bvh_clip *reloaded = support_clip(saved);
    assert_int_equal(reloaded->frame_count, walk->frame_count);
    /* the half-size skeleton walks half as far and as high: its hips at
     * every frame are the walk's (halved above) */
    bvh_clip *original = support_clip(walk_text);
    size_t joints = (size_t)original->joint_count;
    assert_int_equal(reloaded->joint_count, original->joint_count);
    double *pose = malloc(14 * joints * sizeof *pose);
    assert_non_null(pose);
    double *got_t = pose + 4 * joints, *want_t = pose + 11 * joints;
    for (int frame = 0; frame < original->frame_count; frame++) {
        assert_int_equal(bvh_clip_frame_pose(reloaded, frame, pose, got_t), 0);
        assert_int_equal(bvh_clip_frame_pose(original, frame, pose + 7 * joints, want_t), 0);
        for (int k = 0; k < 3; k++) {
            double got = got_t[k];
            double want = 0.5 * want_t[k];
            if (!(fabs(got - want) <= 1e-9 * (1.0 + fabs(want))))
                fail_msg("frame %d: hips[%d] = %.17g, want %.17g", frame, k, got, want);
        }
    }
    free(pose);
    assert_int_equal(made->clip->joint_count, walk->joint_count);
    store_entry_release(made);
    bvh_clip_free(original);
    bvh_clip_free(reloaded);
    free(saved);
    bvh_clip_free(walk);
    free(small_text);
    free(walk_text);
}

static void test_health_metrics_stream_info(void **state)
{
    fixture *f = *state;
    http_response r = run(f, h_healthz, "GET", NULL, NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_string_equal(json_string_value(json_object_get(r.json, "status")), "ok");
    http_response_fini(&r);
    r = run(f, h_metrics, "GET", NULL, NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_non_null(strstr(r.bytes, "bvhd_clips_loaded"));
    http_response_fini(&r);
    api_param junk = {"format", "json"};
    r = run(f, h_metrics, "GET", NULL, NULL, &junk, 1);
    expect_error(&r, API_E_BAD_ARGUMENT, "?format: unknown parameter");
    r = run(f, h_stream_info, "GET", NULL, NULL, NULL, 0);
    assert_string_equal(json_string_value(json_object_get(r.json, "protocol")), "bvhd.v1");
    assert_true(json_is_null(json_object_get(r.json, "url"))); /* no public_stream_url */
    http_response_fini(&r);
    /* public_stream_url is reported as given, by /stream-info and /clips alike */
    snprintf(f->cfg.public_stream_url, sizeof f->cfg.public_stream_url, "/stream");
    r = run(f, h_stream_info, "GET", NULL, NULL, NULL, 0);
    assert_string_equal(json_string_value(json_object_get(r.json, "url")), "/stream");
    assert_int_equal(json_integer_value(json_object_get(r.json, "port")), 8081);
    http_response_fini(&r);
    r = run(f, h_clips, "GET", NULL, NULL, NULL, 0);
    assert_string_equal(json_string_value(json_object_get(json_object_get(r.json, "stream"), "url")),
                        "/stream");
    http_response_fini(&r);
    f->cfg.public_stream_url[0] = '\0';
    f->ctx.ws_port = 0;
    r = run(f, h_stream_info, "GET", NULL, NULL, NULL, 0);
    expect_error(&r, API_E_NOT_FOUND, "no stream");
    f->ctx.ws_port = 8081;
}

static void test_static_files(void **state)
{
    fixture *f = *state;
    char web[128], real[4096], file[160];
    snprintf(web, sizeof web, "%s/web", f->dir);
    assert_int_equal(mkdir(web, 0755), 0);
    snprintf(file, sizeof file, "%s/index.html", web);
    FILE *out = fopen(file, "w");
    fputs("<!doctype html><title>bvhd</title>\n", out);
    fclose(out);
    assert_non_null(realpath(web, real));
    f->ctx.web_root_real = real;
    http_response r = run(f, h_static, "GET", "/", NULL, NULL, 0);
    assert_int_equal(r.code, API_OK);
    assert_true(r.fd >= 0);
    assert_int_equal(r.length, 35);
    assert_non_null(strstr(r.content_type, "text/html"));
    assert_int_equal(r.header_count, 3); /* Last-Modified, Cache-Control, nosniff */
    char etag[64];
    snprintf(etag, sizeof etag, "%s", r.etag);
    http_response_fini(&r); /* closes the file */
    assert_int_equal(r.fd, -1);
    http_request again = {.method = "GET", .params = {"/index.html"}, .if_none_match = etag};
    http_response cached;
    http_response_init(&cached);
    h_static(&f->ctx, &again, &cached);
    assert_int_equal(cached.code, API_NOT_MODIFIED);
    assert_int_equal(cached.fd, -1);
    http_response_fini(&cached);
    r = run(f, h_static, "GET", "/../index.html", NULL, NULL, 0);
    expect_error(&r, API_E_NOT_FOUND, "nothing at");
    f->ctx.web_root_real = NULL;
    r = run(f, h_static, "GET", "/", NULL, NULL, 0);
    expect_error(&r, API_E_NOT_FOUND, NULL);
}

/* PUT and DELETE of one id racing on four threads: a handler never reads
 * an entry after publishing it (another request may free it at once). */
typedef struct {
    fixture *f;
    bool put;
    atomic_int *putting;   /* PUT threads still running; DELETEs spin until 0 */
} racer;

static void *race(void *arg)
{
    racer *r = arg;
    http_request request = {.method = r->put ? "PUT" : "DELETE", .params = {"contested"},
                            .authorization = "Bearer secret", .body = support_reach_bvh,
                            .body_length = r->put ? strlen(support_reach_bvh) : 0};
    for (int i = 0; r->put ? i < 200 : atomic_load(r->putting) > 0; i++) {
        http_response response;
        http_response_init(&response);
        h_clip(&r->f->ctx, &request, &response);
        if (response.code != API_CREATED && response.code != API_NO_CONTENT &&
            response.code != API_E_NOT_FOUND)
            fail_msg("%s: %s", request.method, response.error.message);
        http_response_fini(&response);
    }
    if (r->put)
        atomic_fetch_sub(r->putting, 1);
    return NULL;
}

static void test_put_and_delete_race(void **state)
{
    fixture *f = *state;
    pthread_t threads[4];
    racer racers[4];
    atomic_int putting = 2;
    for (int i = 0; i < 4; i++) {
        racers[i] = (racer){f, i % 2 == 0, &putting};
        assert_int_equal(pthread_create(&threads[i], NULL, race, &racers[i]), 0);
    }
    for (int i = 0; i < 4; i++)
        pthread_join(threads[i], NULL);
    assert_true(store_count(f->clips) == 1 || store_count(f->clips) == 2);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_clips_and_clip, setup, teardown),
        cmocka_unit_test_setup_teardown(test_clip_glb, setup, teardown),
        cmocka_unit_test_setup_teardown(test_frames_and_frame, setup, teardown),
        cmocka_unit_test_setup_teardown(test_pose_rest_bvh, setup, teardown),
        cmocka_unit_test_setup_teardown(test_put_and_delete, setup, teardown),
        cmocka_unit_test_setup_teardown(test_put_when_publishing_fails, setup, teardown),
        cmocka_unit_test_setup_teardown(test_ik, setup, teardown),
        cmocka_unit_test_setup_teardown(test_retarget, setup, teardown),
        cmocka_unit_test_setup_teardown(test_health_metrics_stream_info, setup, teardown),
        cmocka_unit_test_setup_teardown(test_static_files, setup, teardown),
        cmocka_unit_test_setup_teardown(test_put_and_delete_race, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
