/* fuzz_session.c - libFuzzer target: the stream protocol of one connection
 * (server/session.c), driven through its message table with SEQUENCES of
 * messages, as tests/api/test_session.c drives it: a fake clock and io
 * callbacks that check what the connection would carry.
 *
 * An input is lines; each line is one step:
 *   !t        the clock moves to the timer's due time and the timer fires
 *   !tMS      the clock moves MS milliseconds; a timer due by then fires
 *   !rK, !RK  clip "a" (!r) or "b" (!R) is replaced in the store by clip
 *             K (0-9, modulo the clips of fuzz_clips.h plus a humanoid)
 *   !d, !D    clip "a" or "b" is deleted
 *   !h        the hello message;  !b  a binary message from the client
 *   anything else: one text message from the client
 * so orders such as subscribe → ik → replace → ik → timer are found. The
 * store starts with "a" (reach) and "b" (tiny); VMC is on with a recorder
 * and one allowed target, 127.0.0.1:39539. The humanoid clip (for VMC) is
 * clips/walk.bvh cut to 3 frames, read from $BVHD_FUZZ_HUMANOID or the
 * working directory; without it that slot is skipped.
 *
 * Every control message must be a JSON object with a "type" (an error one
 * with a code of api/errors.h), every JSON frame a "frame" object, every
 * schedule a finite delay; ASan and UBSan catch the rest (the
 * use-after-free of issue 10 was a replace between two ik messages).
 * Seeds: tests/fuzz/corpus/session/; tests/api/test_fuzz_replay.c replays
 * them and tests/data/fuzz/session/. */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

#include "api/errors.h"
#include "core/bvh.h"
#include "server/files.h"
#include "server/session.h"
#include "server/store.h"
#include "fuzz_clips.h"

enum { FUZZ_SESSION_MAX_STEPS = 96 };

typedef struct {
    double now;
    bool pending;          /* a timer is asked for */
    double due;            /* its time */
    int controls, frames;
} fuzz_session_io;

static void fuzz_session_control(void *cls, const char *text, size_t length, bool after_frame)
{
    (void)after_frame;
    fuzz_session_io *io = cls;
    json_t *m = json_loadb(text, length, 0, NULL);
    const char *type = json_string_value(json_object_get(m, "type"));
    if (type == NULL)
        abort(); /* every control message is an object with a type */
    if (strcmp(type, "error") == 0) {
        const char *code = json_string_value(json_object_get(m, "code"));
        bool known = false;
        for (int c = API_FIRST_ERROR; code && c < API_CODE_COUNT && !known; c++)
            known = strcmp(code, api_code_name((api_code)c)) == 0;
        if (!known || json_string_value(json_object_get(m, "message")) == NULL ||
            strcmp(code, "internal") == 0)
            abort(); /* internal: "a bug: should never reach a user" */
    }
    json_decref(m);
    io->controls++;
}

static void fuzz_session_frame(void *cls, grid_frame *frame)
{
    fuzz_session_io *io = cls;
    const void *bytes = frame->bytes;
    size_t length = frame->length;
    bool binary = frame->binary;
    if (length == 0)
        abort();
    if (!binary) {
        json_t *m = json_loadb(bytes, length, 0, NULL);
        const char *type = json_string_value(json_object_get(m, "type"));
        if (type == NULL || strcmp(type, "frame") != 0)
            abort();
        json_decref(m);
    }
    io->frames++;
}

static void fuzz_session_schedule(void *cls, double delay_s)
{
    fuzz_session_io *io = cls;
    if (isnan(delay_s) || isinf(delay_s))
        abort();
    io->pending = delay_s >= 0;
    io->due = io->now + (delay_s >= 0 ? delay_s : 0);
}

static void fuzz_session_dropped(void *cls, long long count)
{
    (void)cls;
    if (count <= 0)
        abort();
}

static void fuzz_session_ended(void *cls)
{
    (void)cls;
}

/* The VMC recorder: one sink, checked to be the one opened. */
static int fuzz_session_vmc_sink;

static int fuzz_session_vmc_open(const char *target, void **sink_out, bvhd_error *err)
{
    (void)err;
    if (strcmp(target, "127.0.0.1:39539") != 0)
        abort(); /* only an allowed target is opened */
    *sink_out = &fuzz_session_vmc_sink;
    fuzz_session_vmc_sink++;
    return 0;
}

static int fuzz_session_vmc_send(void *sink, const vmc_frame *frame, double time_s,
                                 bvhd_error *err)
{
    (void)frame;
    (void)err;
    if (sink != &fuzz_session_vmc_sink || fuzz_session_vmc_sink <= 0 || !isfinite(time_s))
        abort();
    return 0;
}

static void fuzz_session_vmc_close(void *sink)
{
    if (sink != &fuzz_session_vmc_sink || fuzz_session_vmc_sink <= 0)
        abort();
    fuzz_session_vmc_sink--;
}

static const session_vmc_ops fuzz_session_vmc_ops = {fuzz_session_vmc_open, fuzz_session_vmc_send,
                                                     fuzz_session_vmc_close};
static const char fuzz_session_targets[1][SESSION_VMC_TARGET_MAX] = {"127.0.0.1:39539"};

/* clips/walk.bvh with its first 3 frames, or NULL. */
static char *fuzz_session_humanoid;

static void fuzz_session_load_humanoid(void)
{
    static bool tried;
    if (tried)
        return;
    tried = true;
    const char *path = getenv("BVHD_FUZZ_HUMANOID");
    char *text;
    size_t length;
    if (files_read_all(path ? path : "clips/walk.bvh", &text, &length))
        return;
    char *motion = strstr(text, "MOTION");
    char *rows = motion ? strstr(motion, "Frame Time:") : NULL;
    rows = rows ? strchr(rows, '\n') : NULL;
    char *end = rows;
    for (int i = 0; i < 3 && end; i++)
        end = strchr(end + 1, '\n');
    if (end == NULL) {
        free(text);
        return;
    }
    size_t head = (size_t)(motion - text);
    size_t body = (size_t)(end + 1 - (rows + 1));
    fuzz_session_humanoid = malloc(head + 64 + body + 1);
    if (fuzz_session_humanoid)
        snprintf(fuzz_session_humanoid, head + 64 + body + 1,
                 "%.*sMOTION\nFrames: 3\nFrame Time: 0.0333333\n%.*s", (int)head, text, (int)body,
                 rows + 1);
    free(text);
}

/* Clip `which`, parsed once per process: each publish is a copy made with
 * bvh_clip_new (parsing the humanoid at every !r4 was 40% of the time). */
static bvh_clip *fuzz_session_parsed[FUZZ_CLIP_COUNT + 1];

static bvh_clip *fuzz_session_clip(int which)
{
    which %= FUZZ_CLIP_COUNT + 1;
    if (fuzz_session_parsed[which] == NULL) {
        const char *text = which < FUZZ_CLIP_COUNT ? fuzz_clip_texts[which] : fuzz_session_humanoid;
        bvhd_error err = {0};
        if (text == NULL || bvh_parse(text, strlen(text), NULL, &fuzz_session_parsed[which], &err))
            return NULL;
    }
    const bvh_clip *parsed = fuzz_session_parsed[which];
    bvh_clip *copy = NULL;
    bvhd_error err = {0};
    if (bvh_clip_new(parsed->joints, parsed->joint_count, parsed->frame_count,
                     parsed->frame_time_s, &copy, &err))
        return NULL;
    if (parsed->frame_count > 0 && parsed->channel_count > 0)
        memcpy(copy->motion, parsed->motion,
               (size_t)parsed->frame_count * (size_t)parsed->channel_count * sizeof *copy->motion);
    if (bvh_clip_derive(copy, &err)) {
        bvh_clip_free(copy);
        return NULL;
    }
    return copy;
}

/* Publish clip `which` under `id` (nothing when it is missing). */
static void fuzz_session_publish(store *clips, const char *id, int which)
{
    bvh_clip *clip = fuzz_session_clip(which);
    if (clip == NULL)
        return;
    store_entry *entry = store_entry_new(id, clip, 7);
    if (entry && store_publish(clips, entry))
        store_entry_release(entry);
}

static void fuzz_session_step(session *ss, store *clips, fuzz_session_io *io, const char *line,
                              size_t length)
{
    double realtime = 1.7e9 + io->now;
    if (length < 2 || line[0] != '!') {
        session_on_message(ss, line, length, io->now, realtime);
        return;
    }
    int digit = length > 2 && line[2] >= '0' && line[2] <= '9' ? line[2] - '0' : 0;
    switch (line[1]) {
    case 't': {
        if (length == 2) {
            if (!io->pending)
                return;
            io->now = io->due;
        } else {
            long ms = 0;
            for (size_t i = 2; i < length && i < 8 && line[i] >= '0' && line[i] <= '9'; i++)
                ms = ms * 10 + (line[i] - '0');
            io->now += ms / 1000.0;
        }
        if (io->pending && io->now >= io->due) {
            io->pending = false;
            session_on_timer(ss, io->now, 1.7e9 + io->now);
        }
        return;
    }
    case 'r': fuzz_session_publish(clips, "a", digit); return;
    case 'R': fuzz_session_publish(clips, "b", digit); return;
    case 'd': store_remove(clips, "a"); return;
    case 'D': store_remove(clips, "b"); return;
    case 'h': session_hello(ss); return;
    case 'b': session_on_binary(ss); return;
    default: session_on_message(ss, line, length, io->now, realtime); return;
    }
}

int fuzz_session_one(const uint8_t *data, size_t size);
int fuzz_session_one(const uint8_t *data, size_t size)
{
    fuzz_session_load_humanoid();
    store *clips = store_new(7);
    if (clips == NULL)
        return 0;
    fuzz_session_publish(clips, "a", 0);
    fuzz_session_publish(clips, "b", 1);
    fuzz_session_io io = {.now = 100.0};
    session_io callbacks = {&io, fuzz_session_control, fuzz_session_frame, fuzz_session_schedule,
                            fuzz_session_dropped, fuzz_session_ended};
    session ss;
    session_init(&ss, clips, 7, &callbacks);
    session_vmc vmc = {&fuzz_session_vmc_ops, fuzz_session_targets, 1};
    session_set_vmc(&ss, &vmc);
    const char *text = (const char *)data, *end = text + size;
    for (int step = 0; step < FUZZ_SESSION_MAX_STEPS && text < end; step++) {
        const char *newline = memchr(text, '\n', (size_t)(end - text));
        const char *line_end = newline ? newline : end;
        fuzz_session_step(&ss, clips, &io, text, (size_t)(line_end - text));
        text = line_end + 1;
    }
    session_fini(&ss);
    if (fuzz_session_vmc_sink != 0)
        abort(); /* every mirror opened was closed */
    store_free(clips);
    return 0;
}

#ifndef BVHD_FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    return fuzz_session_one(data, size);
}
#endif
