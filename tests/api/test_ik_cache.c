/* test_ik_cache.c - the per-clip IK cache (api/ik_run.h: ik_clip_cache) and
 * its use by POST /ik through the store (server/store.h: entry->ik):
 *   - a solve with a cached (reused) plan is the fresh ik_run_solve's,
 *     number for number, for every solver, limits human and none, the
 *     default pole of two_bone, explicit limits, changing targets, spaces,
 *     frames and options, and a plan is really reused;
 *   - a replaced clip never solves with the old entry's map or plans: the
 *     new entry has its own cache, and a non-humanoid clip published under
 *     the id of a humanoid one answers "limits": "none" at once;
 *   - results written with a frame's cached pose texts are byte for byte
 *     the plainly formatted ones; a frame's texts are built on its second
 *     ask, kept for the IK_CLIP_CACHE_FRAMES most recent frames, and a
 *     reference outlives eviction;
 *   - two threads solving on one cache get the single-threaded results. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <jansson.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/encode.h"
#include "api/ik_run.h"
#include "api/jsonw.h"
#include "server/handlers.h"
#include "support.h"

static bvh_clip *walk_clip(void)
{
    FILE *f = fopen("clips/walk.bvh", "rb");
    if (f == NULL)
        fail_msg("clips/walk.bvh does not open (run from the project folder)");
    static char text[1 << 20];
    size_t length = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[length] = '\0';
    return support_clip(text);
}

/* The two solutions carry the same numbers (all but elapsed_us). */
static void expect_same_solution(const ik_solution *a, const ik_solution *b)
{
    const bvh_clip *clip = a->clip;
    size_t n = (size_t)clip->joint_count;
    assert_int_equal(a->reached, b->reached);
    assert_true(a->error == b->error);
    assert_true(a->tolerance == b->tolerance);
    assert_int_equal(a->iterations, b->iterations);
    assert_memory_equal(a->trace, b->trace, (size_t)a->iterations * sizeof(double));
    assert_int_equal(a->chain_count, b->chain_count);
    assert_memory_equal(a->chain, b->chain, (size_t)a->chain_count * sizeof(int));
    assert_int_equal(a->space, b->space);
    assert_memory_equal(a->target, b->target, sizeof a->target);
    assert_int_equal(a->frame, b->frame);
    assert_memory_equal(a->positions, b->positions, n * 3 * sizeof(double));
    assert_memory_equal(a->orientations, b->orientations, n * 4 * sizeof(double));
    assert_memory_equal(a->rotations, b->rotations, n * 4 * sizeof(double));
    assert_memory_equal(a->root_position, b->root_position, 3 * sizeof(double));
    assert_memory_equal(a->channels, b->channels, (size_t)clip->channel_count * sizeof(double));
    assert_int_equal(a->limits, b->limits);
    assert_int_equal(a->has_pole, b->has_pole);
    if (a->has_pole)
        assert_memory_equal(a->pole, b->pole, sizeof a->pole);
}

static double unit_random(uint64_t *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*s >> 11) / 9007199254740992.0;
}

typedef struct {
    const char *start, *end;
    ik_solver solver;
    ik_limits_mode limits;
    bool pole;
    ik_space space;
} goal_kind;

static const goal_kind kinds[] = {
    {"LeftUpLeg", "LeftToeBase_end", IK_CCD, IK_LIMITS_HUMAN, false, IK_SPACE_WORLD},
    {"LeftUpLeg", "LeftToeBase_end", IK_CCD, IK_LIMITS_NONE, false, IK_SPACE_WORLD},
    {"LeftArm", "LeftHand_end", IK_FABRIK, IK_LIMITS_HUMAN, false, IK_SPACE_ROOT},
    {"LeftArm", "LeftHand_end", IK_DLS, IK_LIMITS_HUMAN, false, IK_SPACE_WORLD},
    {"LeftUpLeg", "LeftFoot", IK_TWO_BONE, IK_LIMITS_HUMAN, false, IK_SPACE_WORLD}, /* default pole */
    {"LeftUpLeg", "LeftFoot", IK_CCD, IK_LIMITS_HUMAN, false, IK_SPACE_WORLD}, /* none: same chain */
    {"LeftUpLeg", "LeftFoot", IK_TWO_BONE, IK_LIMITS_HUMAN, true, IK_SPACE_WORLD},
    {"RightArm", "RightHand", IK_TWO_BONE, IK_LIMITS_NONE, false, IK_SPACE_WORLD},
    {"LeftArm", "LeftHand_end", IK_CCD, IK_LIMITS_EXPLICIT, false, IK_SPACE_WORLD},
};
enum { KIND_COUNT = sizeof kinds / sizeof kinds[0] };

/* Request number `i` of kind k: a seeded target near the middle of the
 * body, a frame, options that change from one request to the next. */
static void make_request(const bvh_clip *clip, int k, int i, ik_request *r)
{
    memset(r, 0, sizeof *r);
    uint64_t seed = 0x9e3779b97f4a7c15ULL * (uint64_t)(k * 1000 + i + 1);
    const goal_kind *kind = &kinds[k];
    ik_goal *g = &r->goal;
    snprintf(g->start, sizeof g->start, "%s", kind->start);
    snprintf(g->end, sizeof g->end, "%s", kind->end);
    g->target[0] = -40.0 + 80.0 * unit_random(&seed);
    g->target[1] = 40.0 + 80.0 * unit_random(&seed);
    g->target[2] = -30.0 + 60.0 * unit_random(&seed);
    g->space = kind->space;
    g->options.solver = kind->solver;
    g->options.max_iterations = 5 + i % 40;
    if (i % 3 == 1)
        g->options.tolerance = 0.01 + unit_random(&seed);
    if (kind->pole) {
        g->options.has_pole = true;
        g->options.pole[0] = 10.0;
        g->options.pole[1] = 50.0;
        g->options.pole[2] = 40.0 * unit_random(&seed);
    }
    g->limits_mode = kind->limits;
    if (kind->limits == IK_LIMITS_EXPLICIT) {
        g->limit_count = 1;
        snprintf(g->limits[0].joint, sizeof g->limits[0].joint, "LeftForeArm");
        g->limits[0].max_angle_deg = 10.0 + 20.0 * (i % 4);
    }
    r->source = IK_POSE_FRAME;
    r->frame = (i * 7) % clip->frame_count;
}

static void test_cached_solves_are_fresh_solves(void **state)
{
    (void)state;
    bvh_clip *clip = walk_clip();
    ik_clip_cache *cache;
    bvhd_error err = {0};
    assert_int_equal(ik_clip_cache_new(clip, &cache, &err), 0);
    for (int round = 0; round < 3; round++)
        for (int k = 0; k < KIND_COUNT; k++)
            for (int i = 0; i < 12; i++) {
                ik_request request;
                make_request(clip, k, round * 12 + i, &request);
                ik_solution fresh, cached;
                assert_int_equal(ik_run_solve(clip, &request, &fresh, &err), 0);
                if (ik_run_solve_cached(cache, &request, &cached, &err))
                    fail_msg("kind %d request %d: %s", k, i, err.message);
                expect_same_solution(&fresh, &cached);
                ik_solution_fini(&cached);
                ik_solution_fini(&fresh);
            }
    ik_clip_cache_stats stats;
    ik_clip_cache_stats_get(cache, &stats);
    /* the kinds take turns, more of them than the pool holds: each pooled
     * kind is built again once per round at most, the rest is reused */
    int pooled = KIND_COUNT - 1, requests = 3 * KIND_COUNT * 12;
    assert_true(stats.reused >= (unsigned long)(requests - 12 * 3 - 3 * pooled));
    assert_int_equal(stats.built + stats.reused, requests);
    /* an error leaves the pool as it was, and the next solve still works */
    ik_request bad;
    make_request(clip, 0, 0, &bad);
    bad.frame = clip->frame_count;
    ik_solution s;
    assert_int_equal(ik_run_solve_cached(cache, &bad, &s, &err), BVHD_E_RANGE);
    snprintf(bad.goal.end, sizeof bad.goal.end, "Nope");
    assert_int_equal(ik_run_solve_cached(cache, &bad, &s, &err), BVHD_E_NOT_FOUND);
    ik_clip_cache_free(cache);
    bvh_clip_free(clip);
}

/* A BVH of the walk clip's left leg names and nothing else: not humanoid. */
static const char leg_only_bvh[] =
    "HIERARCHY\nROOT LeftUpLeg\n{\n OFFSET 0 80 0\n CHANNELS 6 Xposition Yposition Zposition "
    "Zrotation Xrotation Yrotation\n JOINT LeftLeg\n {\n  OFFSET 0 -42 0\n  CHANNELS 3 Zrotation "
    "Xrotation Yrotation\n  JOINT LeftFoot\n  {\n   OFFSET 0 -40 0\n   CHANNELS 3 Zrotation "
    "Xrotation Yrotation\n   JOINT LeftToeBase\n   {\n    OFFSET 0 -4 10\n    CHANNELS 3 "
    "Zrotation Xrotation Yrotation\n    End Site\n    {\n     OFFSET 0 0 6\n    }\n   }\n  }\n"
    " }\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n"
    "0 0 0 0 0 0 0 0 0 20 0 0 0 0 0\n0 0 0 0 0 0 0 0 0 20 0 0 0 0 0\n";

/* POST /ik with `body`: the parsed result object (a new reference). */
static json_t *post_ik(handler_context *ctx, const char *body)
{
    http_request request = {.method = "POST", .content_type = "application/json",
                            .body = body, .body_length = strlen(body)};
    http_response r;
    http_response_init(&r);
    h_ik(ctx, &request, &r);
    if (r.code != API_OK)
        fail_msg("POST /ik: %s (%s)", api_code_name(r.code), r.error.message);
    json_error_t jerr;
    json_t *result = json_loadb(r.bytes, r.length, 0, &jerr);
    assert_non_null(result);
    http_response_fini(&r);
    return result;
}

static void test_replaced_clip_never_solves_with_the_old_map(void **state)
{
    (void)state;
    config cfg;
    config_defaults(&cfg);
    metrics stats;
    metrics_init(&stats);
    store *clips = store_new(7);
    handler_context ctx = {.cfg = &cfg, .clips = clips, .stats = &stats};
    store_entry *walk = store_entry_new("x", walk_clip(), 7);
    assert_non_null(walk);
    assert_non_null(walk->ik);
    store_entry_retain(walk);
    assert_int_equal(store_publish(clips, walk), 0);
    const char *body = "{\"clip\":\"x\",\"frame\":0,\"start\":\"LeftUpLeg\",\"end\":"
                       "\"LeftToeBase_end\",\"target\":[6,30,30]}";
    /* twice: the second solve takes the plan the first gave back */
    for (int i = 0; i < 2; i++) {
        json_t *result = post_ik(&ctx, body);
        assert_string_equal(json_string_value(json_object_get(result, "limits")), "human");
        json_decref(result);
    }
    ik_clip_cache_stats counts;
    ik_clip_cache_stats_get(walk->ik, &counts);
    assert_int_equal(counts.built, 1);
    assert_int_equal(counts.reused, 1);

    /* the same id, a clip with the same chain names that is not humanoid;
     * the old entry is still held (its cache and idle plan alive) */
    store_entry_release(support_publish(clips, "x", leg_only_bvh));
    store_entry *leg = store_get(clips, "x");
    assert_ptr_not_equal(leg, walk);
    assert_ptr_not_equal(leg->ik, walk->ik);
    json_t *result = post_ik(&ctx, body);
    assert_string_equal(json_string_value(json_object_get(result, "limits")), "none");
    /* and the numbers are a fresh solve on the new clip */
    ik_request request = {.source = IK_POSE_FRAME, .frame = 0};
    snprintf(request.goal.start, sizeof request.goal.start, "LeftUpLeg");
    snprintf(request.goal.end, sizeof request.goal.end, "LeftToeBase_end");
    request.goal.target[0] = 6;
    request.goal.target[1] = 30;
    request.goal.target[2] = 30;
    ik_solution fresh;
    bvhd_error err = {0};
    assert_int_equal(ik_run_solve(leg->clip, &request, &fresh, &err), 0);
    json_t *channels = json_object_get(result, "channels");
    assert_int_equal(json_array_size(channels), (size_t)leg->clip->channel_count);
    assert_int_equal(json_integer_value(json_object_get(result, "iterations")), fresh.iterations);
    ik_solution_fini(&fresh);
    /* asked again, the frame's texts come from the new entry's cache: the
     * same result */
    for (int i = 0; i < 2; i++) {
        json_t *again = post_ik(&ctx, body);
        json_object_del(again, "elapsed_us");
        json_object_del(result, "elapsed_us");
        assert_true(json_equal(again, result));
        json_decref(again);
    }
    json_decref(result);
    ik_clip_cache_stats_get(leg->ik, &counts);
    assert_int_equal(counts.built, 1);
    assert_int_equal(counts.reused, 2);
    /* the old entry's cache was not touched */
    ik_clip_cache_stats_get(walk->ik, &counts);
    assert_int_equal(counts.built + counts.reused, 2);
    store_entry_release(leg);
    store_entry_release(walk);
    store_free(clips);
}

/* The result text of a solution, with pose texts or without. */
static char *result_text(const ik_solution *s, const api_pose_texts *pose, size_t *length)
{
    jsonw w;
    jsonw_init_growing(&w, 256, 12);
    api_ik_result_write_pose(&w, s, "walk", pose);
    char *text = jsonw_take(&w, length);
    assert_non_null(text);
    return text;
}

static void test_pose_texts_give_the_same_bytes(void **state)
{
    (void)state;
    bvh_clip *clip = walk_clip();
    ik_clip_cache *cache;
    assert_int_equal(ik_clip_cache_new(clip, &cache, NULL), 0);
    int checked_with_texts = 0;
    for (int k = 0; k < KIND_COUNT; k++)
        for (int i = 0; i < 16; i++) {
            ik_request request;
            make_request(clip, k, i, &request);
            request.frame = (i / 2) % 6; /* each frame asked twice in a row */
            bvhd_error err = {0};
            ik_solution s;
            assert_int_equal(ik_run_solve_cached(cache, &request, &s, &err), 0);
            ik_frame_texts *texts = ik_clip_cache_frame_texts(cache, request.frame, 12);
            if (k == 0 && i % 2 == 0 && i < 8)
                assert_null(texts); /* the first ask of a new frame builds nothing */
            size_t plain_length, known_length;
            char *plain = result_text(&s, NULL, &plain_length);
            char *known = result_text(&s, ik_frame_texts_get(texts), &known_length);
            assert_int_equal(plain_length, known_length);
            assert_string_equal(plain, known);
            checked_with_texts += texts != NULL;
            /* a solve given the frame's texts (its channel row from their
             * values) is the same solve, bit for bit */
            ik_solution from;
            assert_int_equal(ik_run_solve_cached_from(cache, &request, texts, &from, &err), 0);
            expect_same_solution(&s, &from);
            ik_solution_fini(&from);
            /* texts of another frame, or at another precision, are not used */
            ik_frame_texts *other = ik_clip_cache_frame_texts(cache, request.frame + 7, 12);
            assert_int_equal(ik_run_solve_cached_from(cache, &request, other, &from, &err), 0);
            expect_same_solution(&s, &from);
            ik_solution_fini(&from);
            free(known);
            known = result_text(&s, ik_frame_texts_get(other), &known_length);
            assert_string_equal(plain, known);
            ik_frame_texts_release(other);
            free(known);
            free(plain);
            ik_frame_texts_release(texts);
            ik_solution_fini(&s);
        }
    assert_true(checked_with_texts >= KIND_COUNT * 6);
    /* a held reference outlives eviction by newer frames */
    assert_null(ik_clip_cache_frame_texts(cache, 50, 12));
    ik_frame_texts *held = ik_clip_cache_frame_texts(cache, 50, 12);
    assert_non_null(held);
    for (int f = 60; f < 60 + IK_CLIP_CACHE_FRAMES; f++) {
        ik_frame_texts_release(ik_clip_cache_frame_texts(cache, f, 12));
        ik_frame_texts_release(ik_clip_cache_frame_texts(cache, f, 12));
    }
    const api_pose_texts *pose = ik_frame_texts_get(held);
    assert_int_equal(pose->count, clip->joint_count * 11 + 3 + clip->channel_count);
    assert_int_equal(pose->text[pose->ends[0]], ',');
    ik_frame_texts_release(held);
    /* frame 50 was evicted: asked again, it is built on the second ask */
    assert_null(ik_clip_cache_frame_texts(cache, 50, 12));
    /* no such frame */
    assert_null(ik_clip_cache_frame_texts(cache, clip->frame_count, 12));
    assert_null(ik_clip_cache_frame_texts(cache, -1, 12));
    ik_clip_cache_free(cache);
    bvh_clip_free(clip);
}

typedef struct {
    ik_clip_cache *cache;
    const bvh_clip *clip;
    int failures;
} thread_job;

static void *solve_many(void *arg)
{
    thread_job *job = arg;
    for (int i = 0; i < 60; i++) {
        int k = i % 2 ? 0 : 4;
        ik_request request;
        make_request(job->clip, k, i, &request);
        ik_solution fresh, cached;
        bvhd_error err = {0};
        if (ik_run_solve(job->clip, &request, &fresh, &err) ||
            ik_run_solve_cached(job->cache, &request, &cached, &err)) {
            job->failures++;
            continue;
        }
        size_t n = (size_t)job->clip->joint_count;
        if (memcmp(fresh.rotations, cached.rotations, n * 4 * sizeof(double)) ||
            memcmp(fresh.channels, cached.channels,
                   (size_t)job->clip->channel_count * sizeof(double)) ||
            fresh.has_pole != cached.has_pole ||
            (fresh.has_pole && memcmp(fresh.pole, cached.pole, sizeof fresh.pole)))
            job->failures++;
        ik_solution_fini(&cached);
        ik_solution_fini(&fresh);
    }
    return NULL;
}

static void test_two_threads_on_one_cache(void **state)
{
    (void)state;
    bvh_clip *clip = walk_clip();
    ik_clip_cache *cache;
    assert_int_equal(ik_clip_cache_new(clip, &cache, NULL), 0);
    thread_job jobs[2] = {{cache, clip, 0}, {cache, clip, 0}};
    pthread_t threads[2];
    for (int t = 0; t < 2; t++)
        assert_int_equal(pthread_create(&threads[t], NULL, solve_many, &jobs[t]), 0);
    for (int t = 0; t < 2; t++)
        pthread_join(threads[t], NULL);
    assert_int_equal(jobs[0].failures + jobs[1].failures, 0);
    ik_clip_cache_free(cache);
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_cached_solves_are_fresh_solves),
        cmocka_unit_test(test_replaced_clip_never_solves_with_the_old_map),
        cmocka_unit_test(test_pose_texts_give_the_same_bytes),
        cmocka_unit_test(test_two_threads_on_one_cache),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
