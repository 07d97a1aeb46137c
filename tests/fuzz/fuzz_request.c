/* fuzz_request.c - libFuzzer target: the request decoders of api/request.c.
 *
 * The first byte picks the decoder (its value modulo 6), the rest is its
 * input:
 *   0 GET /clips/{id}/frames query   "from=1&to=3&step=x" split on & and =
 *   1 GET /clips/{id}/pose query     (a bare "name" has a NULL value, as
 *   2 a route without parameters      the HTTP glue hands it over)
 *   3 a POST /ik body, then solved with ik_run on a small clip when it decodes
 *   4 a POST /clips/{id}/retarget body
 *   5 a stream message
 * Every decoder must either refuse with a code and a message (a JSON path
 * first for bad_argument) or return a struct inside its documented
 * domain. Seeds: tests/fuzz/corpus/request/ (one file per decoder, named
 * by its first byte). tests/api/test_fuzz_replay.c replays the seeds and
 * every input a fuzzer found (tests/data/fuzz/request/) under make test. */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

#include "api/ik_run.h"
#include "api/request.h"
#include "core/bvh.h"
#include "fuzz_clips.h"

enum { FUZZ_REQUEST_MAX_PARAMS = 64 };

/* A refusal names its code and says why; bad_argument starts with a path. */
static void fuzz_request_check_refusal(int rc, const api_error *err)
{
    if (rc < API_FIRST_ERROR || rc >= API_CODE_COUNT || (int)err->code != rc ||
        err->message[0] == '\0')
        abort();
    if (rc == API_E_BAD_ARGUMENT && err->message[0] != '$' && err->message[0] != '?')
        abort();
}

/* Split `text` (NUL-terminated, written over) into query parameters. */
static int fuzz_request_split_query(char *text, api_param *params)
{
    int count = 0;
    char *next = text;
    while (next && count < FUZZ_REQUEST_MAX_PARAMS) {
        char *pair = next;
        char *amp = strchr(pair, '&');
        if (amp)
            *amp = '\0';
        next = amp ? amp + 1 : NULL;
        char *eq = strchr(pair, '=');
        if (eq)
            *eq = '\0';
        params[count].name = pair;
        params[count].value = eq ? eq + 1 : NULL;
        count++;
    }
    return count;
}

static void fuzz_request_query(int which, const uint8_t *data, size_t size)
{
    char *text = malloc(size + 1);
    if (text == NULL)
        return;
    memcpy(text, data, size);
    text[size] = '\0';
    api_param params[FUZZ_REQUEST_MAX_PARAMS];
    api_query query = {params, fuzz_request_split_query(text, params)};
    api_error err = {0};
    int rc;
    if (which == 0) {
        frames_request frames;
        rc = api_decode_frames(&query, &frames, &err);
        if (rc == 0 && (frames.from < 0 || frames.step < 1 ||
                        (frames.to != -1 && frames.to < frames.from)))
            abort();
    } else if (which == 1) {
        pose_request pose;
        rc = api_decode_pose(&query, &pose, &err);
        if (rc == 0 && !isfinite(pose.t))
            abort();
    } else {
        rc = api_decode_no_params(&query, &err);
        if (rc == 0 && query.count != 0)
            abort();
    }
    if (rc)
        fuzz_request_check_refusal(rc, &err);
    free(text);
}

/* A string field holds a NUL-terminated text shorter than its array. */
static void fuzz_request_check_text(const char *text, size_t size)
{
    if (memchr(text, '\0', size) == NULL)
        abort();
}

static void fuzz_request_check_goal(const ik_goal *goal)
{
    fuzz_request_check_text(goal->start, sizeof goal->start);
    fuzz_request_check_text(goal->end, sizeof goal->end);
    for (int i = 0; i < 3; i++)
        if (!isfinite(goal->target[i]))
            abort();
    if (goal->limit_count < 0 || goal->limit_count > IK_MAX_LIMITS ||
        goal->options.max_iterations < 0 || goal->options.max_iterations > IK_MAX_ITERATIONS)
        abort();
}

static void fuzz_request_ik(const char *body, size_t size)
{
    ik_http_request request;
    api_error err = {0};
    int rc = api_decode_ik(body, size, &request, &err);
    if (rc) {
        fuzz_request_check_refusal(rc, &err);
        if (request.channels != NULL)
            abort(); /* a refusal keeps nothing */
        return;
    }
    fuzz_request_check_text(request.clip, sizeof request.clip);
    fuzz_request_check_goal(&request.ik.goal);
    if ((request.ik.source == IK_POSE_CHANNELS) != (request.channels != NULL))
        abort();
    /* solve it as the handler would, on a clip with the goal's chance of
     * naming real joints; the channel count is the handler's to check */
    bvh_clip *clip = NULL;
    bvhd_error parse_err = {0};
    if (bvh_parse(fuzz_reach_bvh, sizeof fuzz_reach_bvh - 1, NULL, &clip, &parse_err))
        abort();
    if (request.ik.source != IK_POSE_CHANNELS || request.channel_count == clip->channel_count) {
        if (request.ik.goal.options.max_iterations > 64)
            request.ik.goal.options.max_iterations = 64; /* speed, not coverage */
        json_t *result = NULL;
        bvhd_error solve_err = {0};
        if (ik_run(clip, &request.ik, &result, NULL, &solve_err) == 0) {
            if (result == NULL)
                abort();
            char *text = json_dumps(result, JSON_COMPACT);
            if (text == NULL)
                abort(); /* a non-finite number jansson cannot write */
            free(text);
            json_decref(result);
        } else if (solve_err.code == 0 || solve_err.message[0] == '\0') {
            abort();
        }
    }
    bvh_clip_free(clip);
    api_ik_http_request_fini(&request);
}

static void fuzz_request_message(const char *text, size_t size)
{
    api_message m;
    api_error err = {0};
    int rc = api_decode_message(text, size, &m, &err);
    if (rc) {
        fuzz_request_check_refusal(rc, &err);
        return;
    }
    if ((unsigned)m.type >= MSG_TYPE_COUNT)
        abort();
    switch (m.type) {
    case MSG_SUBSCRIBE: {
        const subscribe_request *s = &m.as.subscribe;
        fuzz_request_check_text(s->clip, sizeof s->clip);
        if ((s->has_fps && !(s->fps >= 0.1 && s->fps <= 240)) || !(s->speed >= -16) ||
            !(s->speed <= 16) || !isfinite(s->from) ||
            (s->binary_version != 1 && s->binary_version != 2))
            abort();
        break;
    }
    case MSG_IK: fuzz_request_check_goal(&m.as.ik); break;
    case MSG_SEEK:
        if (!m.as.seek.by_frame && !isfinite(m.as.seek.t))
            abort();
        break;
    case MSG_SPEED:
        if (!(m.as.speed >= -16 && m.as.speed <= 16))
            abort();
        break;
    case MSG_VMC:
        fuzz_request_check_text(m.as.vmc.to, sizeof m.as.vmc.to);
        if (!m.as.vmc.stop && m.as.vmc.to[0] == '\0')
            abort();
        break;
    default: break;
    }
}

int fuzz_request_one(const uint8_t *data, size_t size);
int fuzz_request_one(const uint8_t *data, size_t size)
{
    if (size == 0)
        return 0;
    int which = data[0] % 6;
    const char *text = (const char *)data + 1;
    size_t length = size - 1;
    if (which <= 2) {
        fuzz_request_query(which, data + 1, length);
    } else if (which == 3) {
        fuzz_request_ik(text, length);
    } else if (which == 4) {
        retarget_request r;
        api_error err = {0};
        int rc = api_decode_retarget(text, length, &r, &err);
        if (rc)
            fuzz_request_check_refusal(rc, &err);
        else {
            fuzz_request_check_text(r.onto, sizeof r.onto);
            fuzz_request_check_text(r.id, sizeof r.id);
        }
    } else {
        fuzz_request_message(text, length);
    }
    return 0;
}

#ifndef BVHD_FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    return fuzz_request_one(data, size);
}
#endif
