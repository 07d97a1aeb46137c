/* stream.c - the WebSocket stream: sessions, scheduling, messages.
 *
 * Layers: clocks → session state (subscription, playback, IK, the one
 * waiting frame, the control-message queue) → frame building (cached FRAME
 * text when the pose is an exact frame, else sample + FK [+ IK] + encode)
 * → client messages → the libwebsockets callback → thread and lifetime.
 * Everything except stream_client_metrics() and stream_stop() runs on the
 * service thread.
 */
#include "server/stream.h"

#include <jansson.h>
#include <libwebsockets.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "api/encode.h"
#include "api/ik_options.h"
#include "api/le_bytes.h"
#include "api/version.h"
#include "core/fk.h"
#include "core/ik.h"
#include "core/sample.h"

enum { MAX_SESSIONS_LISTED = 100000 };

/* ======================================================================
 * clocks
 * ====================================================================== */

static double monotonic_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static double realtime_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* ======================================================================
 * state
 * ====================================================================== */

typedef struct {
    unsigned char *data; /* LWS_PRE bytes of headroom, then the message */
    size_t length;
    bool binary;
} message;

typedef struct session {
    struct lws *wsi;
    struct stream *owner;
    unsigned long id;
    lws_sorted_usec_list_t timer;

    /* subscription */
    bool subscribed, live, loop, paused, binary, ended;
    char clip_id[132];
    store_entry *entry;
    double fps, speed;
    double anchor_mono, anchor_t; /* clip time t = anchor_t + (now - anchor_mono) · speed */
    double schedule_start;        /* frame k due at schedule_start + k / fps */
    long long k;

    /* IK applied on top of the motion */
    bool ik_on;
    char ik_start[128], ik_end[128];
    double ik_target[3];
    ik_options ik;
    ik_chain *chain;
    int buffer_joints;
    double *pose;   /* local rotations (J×4), translations (J×3), solved (J×7), FK (J×7) */
    double *trace;

    /* output */
    message pending;              /* the one frame waiting to be written */
    size_t pending_capacity;
    bool has_pending;
    message *control;             /* ring of control messages, control_capacity slots */
    int control_head, control_count, control_capacity;
    bool end_after_frame;         /* send "end" once the waiting frame is written */
    atomic_ulong frames_sent, frames_dropped;

    /* input */
    char *rx;
    size_t rx_length;
    double rate_window;
    int rate_count;
} session;

struct stream {
    const config *cfg;
    store *clips;
    metrics *stats;
    struct lws_context *context;
    pthread_t thread;
    atomic_bool stopping;
    int port;
    unsigned long next_id;
    pthread_mutex_t sessions_lock; /* guards the list below (read by /metrics) */
    session **sessions;
    size_t session_count, session_capacity;
    lws_retry_bo_t retry;
};

/* ======================================================================
 * output queues
 * ====================================================================== */

static message message_new(const void *payload, size_t length, bool binary)
{
    message m = {malloc(LWS_PRE + length + 1), length, binary};
    if (m.data)
        memcpy(m.data + LWS_PRE, payload, length);
    return m;
}

/* Queue a control message (hello, error, ack): never dropped; false when
 * the queue is full (a client that sends and never reads). */
static bool queue_control(session *ss, char *json_text)
{
    if (json_text == NULL)
        return false;
    if (ss->control_count == ss->control_capacity) {
        free(json_text);
        return false;
    }
    message m = message_new(json_text, strlen(json_text), false);
    free(json_text);
    if (m.data == NULL)
        return false;
    ss->control[(ss->control_head + ss->control_count) % ss->control_capacity] = m;
    ss->control_count++;
    lws_callback_on_writable(ss->wsi);
    return true;
}

static bool send_json(session *ss, json_t *value)
{
    char *text = value ? json_dumps(value, JSON_COMPACT | JSON_REAL_PRECISION(
                                                              ss->owner->cfg->json_precision))
                       : NULL;
    json_decref(value);
    return queue_control(ss, text);
}

static bool send_error(session *ss, const char *code, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
static bool send_error(session *ss, const char *code, const char *format, ...)
{
    char text[400];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    for (char *p = text; *p; p++)
        if ((unsigned char)*p >= 0x80 || (unsigned char)*p < 0x20)
            *p = '?';
    return send_json(ss, json_pack("{s:s, s:s, s:s}", "type", "error", "code", code, "message", text));
}

/* Make `length` bytes the waiting frame; a frame still waiting is dropped. */
static void set_pending(session *ss, const void *payload, size_t length, bool binary)
{
    if (ss->pending_capacity < LWS_PRE + length + 1) {
        size_t capacity = LWS_PRE + length + 1 + 1024;
        unsigned char *grown = realloc(ss->pending.data, capacity);
        if (grown == NULL)
            return;
        ss->pending.data = grown;
        ss->pending_capacity = capacity;
    }
    if (ss->has_pending) {
        atomic_fetch_add_explicit(&ss->frames_dropped, 1, memory_order_relaxed);
        atomic_fetch_add_explicit(&ss->owner->stats->ws_frames_dropped, 1, memory_order_relaxed);
    }
    memcpy(ss->pending.data + LWS_PRE, payload, length);
    ss->pending.length = length;
    ss->pending.binary = binary;
    ss->has_pending = true;
    lws_callback_on_writable(ss->wsi);
}

/* ======================================================================
 * frames
 * ====================================================================== */

static void end_subscription(session *ss)
{
    lws_sul_cancel(&ss->timer);
    ss->subscribed = false;
    ss->ik_on = false;
    ik_chain_free(ss->chain);
    ss->chain = NULL;
    store_entry_release(ss->entry);
    ss->entry = NULL;
}

/* Size the pose buffers for the entry's skeleton. */
static bool ensure_buffers(session *ss, const bvh_clip *clip)
{
    if (ss->buffer_joints == clip->joint_count && ss->pose)
        return true;
    free(ss->pose);
    free(ss->trace);
    ss->pose = malloc((size_t)clip->joint_count * 21 * sizeof(double));
    ss->trace = malloc(IK_MAX_ITERATIONS * sizeof(double));
    ss->buffer_joints = ss->pose && ss->trace ? clip->joint_count : 0;
    return ss->buffer_joints > 0;
}

/* (Re)build the IK chain on the current entry; false (and an error sent)
 * when its joints are not in the clip. */
static bool build_chain(session *ss)
{
    ik_chain_free(ss->chain);
    ss->chain = NULL;
    const bvh_clip *clip = ss->entry->clip;
    int start = bvh_find_joint(clip, ss->ik_start), end = bvh_find_joint(clip, ss->ik_end);
    if (start < 0 || end < 0) {
        send_error(ss, "not_found", "unknown joint '%.100s'", start < 0 ? ss->ik_start : ss->ik_end);
        return false;
    }
    bvhd_error err = {0};
    if (ik_chain_new(clip, start, end, &ss->chain, &err)) {
        send_error(ss, bvhd_code_name(err.code), "%s", err.message);
        return false;
    }
    return true;
}

/* Current clip time of the playback. */
static double playback_time(const session *ss, double now)
{
    if (ss->paused)
        return ss->anchor_t;
    return ss->anchor_t + (now - ss->anchor_mono) * ss->speed;
}


/* Build and queue the frame at clip time t (live_frame >= 0: that exact
 * frame of the live channel). */
static void emit_frame(session *ss, double t, long long live_frame)
{
    stream *st = ss->owner;
    /* the clip may have been replaced or deleted since the last frame */
    store_entry *current = store_get(st->clips, ss->clip_id);
    if (current == NULL) {
        send_error(ss, "clip_deleted", "clip '%s' was deleted; the stream has ended", ss->clip_id);
        end_subscription(ss);
        return;
    }
    if (current != ss->entry) {
        store_entry_release(ss->entry);
        ss->entry = current;
        if (!ensure_buffers(ss, current->clip)) {
            send_error(ss, "no_memory", "out of memory");
            end_subscription(ss);
            return;
        }
        if (ss->ik_on && !build_chain(ss))
            ss->ik_on = false;
    } else {
        store_entry_release(current);
    }
    store_entry *e = ss->entry;
    const bvh_clip *clip = e->clip;
    if (clip->frame_count == 0)
        return;
    size_t joints = (size_t)clip->joint_count;
    int frames = clip->frame_count;

    /* which pose: an exact frame, or an interpolation */
    int frame;
    double position;
    if (live_frame >= 0) {
        frame = (int)(live_frame % frames);
        position = frame;
        t = frame * clip->frame_time_s;
    } else {
        double duration = frames * clip->frame_time_s;
        if (ss->loop) {
            t = fmod(t, duration);
            if (t < 0)
                t += duration;
        } else {
            double last = (frames - 1) * clip->frame_time_s;
            t = t < 0 ? 0 : t > last ? last : t;
        }
        position = t / clip->frame_time_s;
        double nearest = floor(position + 0.5);
        if (fabs(position - nearest) < 1e-6) {
            if (nearest >= frames && ss->loop) { /* a hair below the duration: frame 0 */
                nearest = 0.0;
                t = 0.0;
            }
            if (nearest < frames)
                position = nearest;
        }
        frame = (int)floor(position);
        if (frame >= frames)
            frame = frames - 1;
    }
    bool exact = position == (double)frame;
    double *local_r = ss->pose, *local_t = local_r + joints * 4;
    double *solved_r = local_t + joints * 3, *solved_t = solved_r + joints * 4;
    double *pos = solved_t + joints * 3, *ori = pos + joints * 3;
    const double *out_pos, *out_ori;
    ik_result result = {.trace = ss->trace};
    bool with_ik = ss->ik_on && ss->chain;
    if (exact && !with_ik) {
        out_pos = e->positions + (size_t)frame * joints * 3;
        out_ori = e->orientations + (size_t)frame * joints * 4;
    } else {
        if (exact) {
            memcpy(local_r, clip->local_rotations + (size_t)frame * joints * 4, joints * 4 * sizeof(double));
            memcpy(local_t, clip->local_translations + (size_t)frame * joints * 3, joints * 3 * sizeof(double));
        } else {
            sample_pose(clip, t, ss->loop, local_r, local_t, NULL);
        }
        if (with_ik) {
            bvhd_error err = {0};
            if (ik_solve(ss->chain, &ss->ik, local_r, local_t, ss->ik_target, solved_r, solved_t,
                         &result, &err)) {
                send_error(ss, bvhd_code_name(err.code), "ik: %s", err.message);
                ss->ik_on = false;
                with_ik = false;
            } else {
                local_r = solved_r;
                local_t = solved_t;
            }
        }
        fk_pose(clip, local_r, local_t, pos, ori);
        out_pos = pos;
        out_ori = ori;
    }

    if (ss->binary) {
        /* "BVHS", version 1, frame, joints, t (f64), flags (bit 0 IK on,
         * bit 1 reached), IK iterations (u16), IK error (f32); positions */
        size_t length = 32 + joints * 12;
        unsigned char *data = malloc(length);
        if (data == NULL)
            return;
        memcpy(data, "BVHS", 4);
        le_put_u32(data + 4, 1);
        le_put_u32(data + 8, (uint32_t)frame);
        le_put_u32(data + 12, (uint32_t)joints);
        le_put_f64(data + 16, t);
        unsigned flags = (with_ik ? 1u : 0u) | (with_ik && result.reached ? 2u : 0u);
        unsigned iterations = with_ik ? (unsigned)result.iterations : 0u;
        le_put_u32(data + 24, flags | (iterations > 0xffff ? 0xffffu : iterations) << 16);
        le_put_f32(data + 28, with_ik ? result.error : 0.0);
        for (size_t i = 0; i < joints * 3; i++)
            le_put_f32(data + 32 + 4 * i, out_pos[i]);
        set_pending(ss, data, length, true);
        free(data);
        return;
    }
    /* JSON: {"type":"frame","clip","t"[,"live"][,"ik"], + the FRAME fields}
     * — the head and the FRAME are each encoded by jansson and joined */
    json_t *head = json_pack("{s:s, s:s, s:f}", "type", "frame", "clip", e->id, "t", t);
    if (head && live_frame >= 0)
        json_object_set_new(head, "live", json_true());
    if (head && with_ik)
        json_object_set_new(head, "ik", json_pack("{s:b, s:f, s:i}", "reached", result.reached,
                                                  "error", result.error, "iterations",
                                                  result.iterations));
    int precision = st->cfg->json_precision;
    char *head_text = head ? json_dumps(head, JSON_COMPACT | JSON_REAL_PRECISION(precision)) : NULL;
    json_decref(head);
    char *body_text = NULL;
    const char *frame_text;
    size_t frame_length;
    if (exact && !with_ik) {
        frame_text = store_frame_json(e, frame, &frame_length);
    } else {
        json_t *object = api_frame_new(clip, frame, t, out_pos, out_ori);
        body_text = object ? json_dumps(object, JSON_COMPACT | JSON_REAL_PRECISION(precision)) : NULL;
        json_decref(object);
        frame_text = body_text;
        frame_length = body_text ? strlen(body_text) : 0;
    }
    if (head_text && frame_text && frame_length >= 2) {
        size_t head_length = strlen(head_text);
        size_t length = head_length - 1 + 1 + frame_length - 1;
        char *joined = malloc(length + 1);
        if (joined) {
            memcpy(joined, head_text, head_length - 1);      /* drop the head's '}' */
            joined[head_length - 1] = ',';
            memcpy(joined + head_length, frame_text + 1, frame_length - 1); /* drop the FRAME's '{' */
            set_pending(ss, joined, length, false);
            free(joined);
        }
    }
    free(head_text);
    free(body_text);
}

/* ======================================================================
 * scheduling
 * ====================================================================== */

static void schedule_next(session *ss);
static void on_timer(lws_sorted_usec_list_t *timer);
static void schedule_watch(session *ss);

/* While paused (or ended), look at the clip once a second, so that a
 * deleted clip ends the subscription even when no frame is due. */
static void schedule_watch(session *ss)
{
    lws_sul_schedule(ss->owner->context, 0, &ss->timer, on_timer, (lws_usec_t)1000000);
}

static void on_timer(lws_sorted_usec_list_t *timer)
{
    session *ss = lws_container_of(timer, session, timer);
    if (!ss->subscribed)
        return;
    if (ss->paused || ss->ended) {
        store_entry *current = store_get(ss->owner->clips, ss->clip_id);
        if (current == NULL) {
            send_error(ss, "clip_deleted", "clip '%s' was deleted; the stream has ended",
                       ss->clip_id);
            end_subscription(ss);
            return;
        }
        store_entry_release(current);
        schedule_watch(ss);
        return;
    }
    if (ss->live) {
        double ft = ss->entry->clip->frame_time_s;
        long long absolute = (long long)floor(realtime_s() / ft + 1e-9);
        emit_frame(ss, 0.0, absolute);
    } else {
        double due = ss->schedule_start + (double)ss->k / ss->fps;
        double t = ss->anchor_t + (due - ss->anchor_mono) * ss->speed;
        emit_frame(ss, t, -1);
        if (ss->subscribed && !ss->loop && ss->entry) {
            double last = (ss->entry->clip->frame_count - 1) * ss->entry->clip->frame_time_s;
            double slack = 1e-9 * (last > 1.0 ? last : 1.0);
            if ((ss->speed > 0 && t >= last - slack) || (ss->speed < 0 && t <= slack)) {
                ss->ended = true;
                ss->paused = true;
                ss->anchor_t = ss->speed > 0 ? last : 0.0;
                /* "end" follows the last frame on the wire */
                if (ss->has_pending)
                    ss->end_after_frame = true;
                else
                    send_json(ss, json_pack("{s:s, s:f}", "type", "end", "t", ss->anchor_t));
                schedule_watch(ss);
                return;
            }
        }
        ss->k++;
    }
    if (ss->subscribed)
        schedule_next(ss);
}

/* Arm the timer for the next frame: k / fps after the schedule start, or
 * the next frame boundary of the live channel. A schedule that fell behind
 * by more than a frame skips ahead rather than bursting. */
static void schedule_next(session *ss)
{
    double delay;
    if (ss->live) {
        double ft = ss->entry->clip->frame_time_s;
        double now = realtime_s();
        double next = (floor(now / ft + 1e-9) + 1.0) * ft;
        delay = next - now;
    } else {
        double now = monotonic_s();
        double due = ss->schedule_start + (double)ss->k / ss->fps;
        if (due < now - 1.0 / ss->fps) {
            long long behind = (long long)floor((now - ss->schedule_start) * ss->fps);
            if (behind > ss->k) {
                unsigned long skipped = (unsigned long)(behind - ss->k);
                atomic_fetch_add_explicit(&ss->frames_dropped, skipped, memory_order_relaxed);
                atomic_fetch_add_explicit(&ss->owner->stats->ws_frames_dropped, skipped,
                                          memory_order_relaxed);
                ss->k = behind;
            }
            due = ss->schedule_start + (double)ss->k / ss->fps;
        }
        delay = due - now;
    }
    if (!(delay > 0))
        delay = 0;
    if (delay > 60.0) /* never more than a minute between looks */
        delay = 60.0;
    lws_sul_schedule(ss->owner->context, 0, &ss->timer, on_timer, (lws_usec_t)(delay * 1e6));
}

/* Restart frame timing from now (after subscribe, resume, speed, seek);
 * the caller has set anchor_t to the clip time that plays now. */
static void restart_schedule(session *ss)
{
    double now = monotonic_s();
    ss->anchor_mono = now;
    ss->schedule_start = now;
    ss->k = 0;
    if (ss->subscribed && !ss->paused)
        schedule_next(ss);
}

/* ======================================================================
 * client messages
 * ====================================================================== */

static bool number_field(json_t *object, const char *key, double *out)
{
    json_t *v = json_object_get(object, key);
    if (v == NULL)
        return true;
    if (!json_is_number(v) || !isfinite(json_number_value(v)))
        return false;
    *out = json_number_value(v);
    return true;
}

static json_t *state_message(session *ss, const char *of)
{
    return json_pack("{s:s, s:s, s:s, s:b, s:f, s:f}", "type", "ack", "of", of, "clip", ss->clip_id,
                     "paused", ss->paused, "t", playback_time(ss, monotonic_s()), "speed", ss->speed);
}

static void on_subscribe(session *ss, json_t *m)
{
    json_t *clip = json_object_get(m, "clip");
    if (!json_is_string(clip)) {
        send_error(ss, "bad_argument", "subscribe needs \"clip\": an id from the hello message");
        return;
    }
    store_entry *e = store_valid_id(json_string_value(clip))
                         ? store_get(ss->owner->clips, json_string_value(clip))
                         : NULL;
    if (e == NULL) {
        send_error(ss, "not_found", "no clip '%.128s'", json_string_value(clip));
        return;
    }
    double fps = 1.0 / e->clip->frame_time_s, speed = 1.0, from = 0.0;
    json_t *live = json_object_get(m, "live"), *loop = json_object_get(m, "loop"),
           *format = json_object_get(m, "format");
    const char *problem = NULL;
    if (!number_field(m, "fps", &fps) || !(fps >= 0.1 && fps <= 240))
        problem = "\"fps\" must be a number from 0.1 to 240";
    else if (!number_field(m, "speed", &speed) || !(fabs(speed) <= 16))
        problem = "\"speed\" must be a number in [-16, 16]";
    else if (!number_field(m, "from", &from))
        problem = "\"from\" must be a number of seconds";
    else if ((live && !json_is_boolean(live)) || (loop && !json_is_boolean(loop)))
        problem = "\"live\" and \"loop\" must be true or false";
    else if (format && (!json_is_string(format) || (strcmp(json_string_value(format), "json") &&
                                                    strcmp(json_string_value(format), "binary"))))
        problem = "\"format\" must be \"json\" or \"binary\"";
    if (problem || e->clip->frame_count == 0) {
        send_error(ss, "bad_argument", "%s", problem ? problem : "the clip has no frames");
        store_entry_release(e);
        return;
    }
    end_subscription(ss); /* one subscription per connection: a new one replaces it */
    ss->entry = e;
    if (!ensure_buffers(ss, e->clip)) {
        send_error(ss, "no_memory", "out of memory");
        end_subscription(ss);
        return;
    }
    snprintf(ss->clip_id, sizeof ss->clip_id, "%s", e->id);
    ss->subscribed = true;
    ss->live = json_is_true(live);
    ss->loop = loop ? json_is_true(loop) : true;
    ss->binary = format && strcmp(json_string_value(format), "binary") == 0;
    ss->fps = ss->live ? 1.0 / e->clip->frame_time_s : fps;
    ss->speed = ss->live ? 1.0 : speed;
    ss->paused = false;
    ss->ended = false;
    ss->anchor_t = from;
    ss->anchor_mono = monotonic_s();
    send_json(ss, json_pack("{s:s, s:s, s:f, s:b, s:s, s:i}", "type", "subscribed", "clip", e->id,
                            "fps", ss->fps, "live", ss->live, "format",
                            ss->binary ? "binary" : "json", "joints", e->clip->joint_count));
    restart_schedule(ss);
}

static void on_ik(session *ss, json_t *m)
{
    if (!ss->subscribed) {
        send_error(ss, "bad_argument", "subscribe to a clip before sending ik");
        return;
    }
    json_t *start = json_object_get(m, "start"), *end = json_object_get(m, "end");
    double point[3];
    if (!json_is_string(start) || !json_is_string(end) ||
        api_json_point(json_object_get(m, "target"), point)) {
        send_error(ss, "bad_argument", "ik needs \"start\", \"end\" (joint names) and \"target\": [x, y, z]");
        return;
    }
    ik_options options = {0};
    char problem[160];
    if (api_ik_options_read(m, &options, problem, sizeof problem)) {
        send_error(ss, "bad_argument", "%s", problem);
        return;
    }
    bool same_chain = ss->chain && strcmp(ss->ik_start, json_string_value(start)) == 0 &&
                      strcmp(ss->ik_end, json_string_value(end)) == 0;
    snprintf(ss->ik_start, sizeof ss->ik_start, "%s", json_string_value(start));
    snprintf(ss->ik_end, sizeof ss->ik_end, "%s", json_string_value(end));
    if (!same_chain && !build_chain(ss)) {
        ss->ik_on = false;
        return;
    }
    memcpy(ss->ik_target, point, sizeof point);
    ss->ik = options;
    ss->ik_on = true;
    if (ss->paused) /* show the new pose even while paused */
        emit_frame(ss, ss->anchor_t, -1);
}

static void on_message(session *ss, const char *text, size_t length)
{
    json_error_t jerr;
    json_t *m = json_loadb(text, length, 0, &jerr);
    if (m == NULL) {
        send_error(ss, "bad_json", "malformed JSON at line %d, column %d: %s", jerr.line,
                   jerr.column, jerr.text);
        return;
    }
    const char *type = json_string_value(json_object_get(m, "type"));
    double now = monotonic_s();
    if (!json_is_object(m) || type == NULL) {
        send_error(ss, "bad_argument", "a message is a JSON object with a \"type\"");
    } else if (strcmp(type, "subscribe") == 0) {
        on_subscribe(ss, m);
    } else if (strcmp(type, "ik") == 0) {
        on_ik(ss, m);
    } else if (strcmp(type, "ping") == 0) {
        send_json(ss, json_pack("{s:s}", "type", "pong"));
    } else if (strcmp(type, "ik_clear") == 0) {
        ss->ik_on = false;
        if (ss->subscribed && ss->paused) /* show the motion's own pose again */
            emit_frame(ss, ss->anchor_t, -1);
        send_json(ss, json_pack("{s:s, s:s}", "type", "ack", "of", "ik_clear"));
    } else if (!ss->subscribed) {
        send_error(ss, "bad_argument", "'%.32s' needs a subscription first", type);
    } else if (ss->live) {
        send_error(ss, "bad_argument", "a live subscription follows the shared clock: '%.32s' "
                   "does not apply", type);
    } else if (strcmp(type, "pause") == 0) {
        ss->anchor_t = playback_time(ss, now);
        ss->anchor_mono = now;
        ss->paused = true;
        schedule_watch(ss);
        send_json(ss, state_message(ss, "pause"));
    } else if (strcmp(type, "resume") == 0) {
        if (ss->paused) {
            ss->anchor_mono = now;
            ss->paused = false;
            ss->ended = false;
            restart_schedule(ss);
        }
        send_json(ss, state_message(ss, "resume"));
    } else if (strcmp(type, "seek") == 0) {
        double t = 0.0;
        json_t *tv = json_object_get(m, "t"), *fv = json_object_get(m, "frame");
        bool ok = false;
        if (fv && json_is_integer(fv)) {
            /* by frame number: exact, whatever the printed frame time */
            t = (double)json_integer_value(fv) * ss->entry->clip->frame_time_s;
            ok = true;
        } else if (tv && json_is_number(tv) && isfinite(json_number_value(tv))) {
            t = json_number_value(tv);
            ok = true;
        }
        if (!ok) {
            send_error(ss, "bad_argument", "seek needs \"t\": seconds, or \"frame\": a frame number");
        } else {
            ss->anchor_t = t;
            ss->anchor_mono = now;
            ss->ended = false;
            if (ss->paused)
                emit_frame(ss, t, -1);
            else
                restart_schedule(ss);
            send_json(ss, state_message(ss, "seek"));
        }
    } else if (strcmp(type, "speed") == 0) {
        json_t *v = json_object_get(m, "value");
        if (!json_is_number(v) || !(fabs(json_number_value(v)) <= 16)) {
            send_error(ss, "bad_argument", "speed needs \"value\" in [-16, 16]");
        } else {
            ss->anchor_t = playback_time(ss, now);
            ss->anchor_mono = now;
            ss->speed = json_number_value(v);
            if (!ss->paused)
                restart_schedule(ss);
            send_json(ss, state_message(ss, "speed"));
        }
    } else {
        send_error(ss, "bad_argument", "unknown message type '%.32s'", type);
    }
    json_decref(m);
}

/* ======================================================================
 * the libwebsockets callback
 * ====================================================================== */

static int close_with(struct lws *wsi, enum lws_close_status status, const char *reason)
{
    lws_close_reason(wsi, status, (unsigned char *)reason, strlen(reason));
    return -1;
}

static void register_session(stream *st, session *ss)
{
    pthread_mutex_lock(&st->sessions_lock);
    if (st->session_count == st->session_capacity) {
        size_t capacity = st->session_capacity ? st->session_capacity * 2 : 64;
        session **grown = realloc(st->sessions, capacity * sizeof *grown);
        if (grown) {
            st->sessions = grown;
            st->session_capacity = capacity;
        }
    }
    if (st->session_count < st->session_capacity)
        st->sessions[st->session_count++] = ss;
    pthread_mutex_unlock(&st->sessions_lock);
}

static void unregister_session(stream *st, session *ss)
{
    pthread_mutex_lock(&st->sessions_lock);
    for (size_t i = 0; i < st->session_count; i++)
        if (st->sessions[i] == ss) {
            st->sessions[i] = st->sessions[--st->session_count];
            break;
        }
    pthread_mutex_unlock(&st->sessions_lock);
}

static int on_event(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
                    size_t len)
{
    session *ss = user;
    struct lws_context *context = lws_get_context(wsi);
    stream *st = context ? lws_context_user(context) : NULL;
    switch (reason) {
    case LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION: {
        char uri[64];
        if (lws_hdr_copy(wsi, uri, sizeof uri, WSI_TOKEN_GET_URI) <= 0 || strcmp(uri, "/stream") != 0)
            return 1; /* only /stream upgrades */
        return 0;
    }
    case LWS_CALLBACK_ESTABLISHED: {
        memset(ss, 0, sizeof *ss);
        ss->wsi = wsi;
        ss->owner = st;
        ss->id = ++st->next_id;
        ss->fps = 30;
        ss->speed = 1;
        ss->rate_window = monotonic_s();
        /* room for a second's worth of replies at the message rate limit:
         * only a client that sends and never reads fills it */
        ss->control_capacity = st->cfg->ws_max_messages_per_s + 16;
        ss->control = calloc((size_t)ss->control_capacity, sizeof *ss->control);
        long clients = atomic_fetch_add(&st->stats->ws_clients, 1) + 1;
        register_session(st, ss);
        if (ss->control == NULL)
            return close_with(wsi, LWS_CLOSE_STATUS_UNEXPECTED_CONDITION, "out of memory");
        if (clients > st->cfg->ws_max_clients)
            return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "too many clients");
        size_t count;
        store_entry **list = store_list(st->clips, &count);
        json_t *ids = json_array();
        for (size_t i = 0; i < count; i++) {
            json_array_append_new(ids, json_string(list[i]->id));
            store_entry_release(list[i]);
        }
        free(list);
        send_json(ss, json_pack("{s:s, s:s, s:s, s:s, s:o}", "type", "hello", "server", "bvhd",
                                "version", BVHD_VERSION, "protocol", "bvhd.v1", "clips", ids));
        return 0;
    }
    case LWS_CALLBACK_RECEIVE: {
        if (ss->rx_length + len > (size_t)st->cfg->ws_max_message_bytes)
            return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "message too large");
        char *grown = realloc(ss->rx, ss->rx_length + len + 1);
        if (grown == NULL)
            return close_with(wsi, LWS_CLOSE_STATUS_UNEXPECTED_CONDITION, "out of memory");
        ss->rx = grown;
        memcpy(ss->rx + ss->rx_length, in, len);
        ss->rx_length += len;
        if (!lws_is_final_fragment(wsi))
            return 0;
        double now = monotonic_s();
        if (now - ss->rate_window >= 1.0) {
            ss->rate_window = now;
            ss->rate_count = 0;
        }
        if (++ss->rate_count > st->cfg->ws_max_messages_per_s)
            return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "message rate limit");
        if (lws_frame_is_binary(wsi))
            send_error(ss, "bad_argument", "messages to the server are JSON text");
        else
            on_message(ss, ss->rx, ss->rx_length);
        ss->rx_length = 0;
        if (ss->control_count == ss->control_capacity)
            return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "not reading replies");
        return 0;
    }
    case LWS_CALLBACK_SERVER_WRITEABLE: {
        message *m = NULL;
        bool control = false;
        if (ss->control_count) {
            m = &ss->control[ss->control_head];
            control = true;
        } else if (ss->has_pending) {
            m = &ss->pending;
        }
        if (m == NULL)
            return 0;
        int n = lws_write(wsi, m->data + LWS_PRE, m->length,
                          m->binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT);
        if (n < (int)m->length)
            return -1;
        if (control) {
            free(m->data);
            ss->control_head = (ss->control_head + 1) % ss->control_capacity;
            ss->control_count--;
        } else {
            ss->has_pending = false;
            atomic_fetch_add_explicit(&ss->frames_sent, 1, memory_order_relaxed);
            atomic_fetch_add_explicit(&st->stats->ws_frames_sent, 1, memory_order_relaxed);
            if (ss->end_after_frame) {
                ss->end_after_frame = false;
                send_json(ss, json_pack("{s:s, s:f}", "type", "end", "t", ss->anchor_t));
            }
        }
        if (ss->control_count || ss->has_pending)
            lws_callback_on_writable(wsi);
        return 0;
    }
    case LWS_CALLBACK_CLOSED:
        if (ss->owner == NULL)
            return 0;
        unregister_session(st, ss);
        atomic_fetch_sub(&st->stats->ws_clients, 1);
        end_subscription(ss);
        while (ss->control_count) {
            free(ss->control[ss->control_head].data);
            ss->control_head = (ss->control_head + 1) % ss->control_capacity;
            ss->control_count--;
        }
        free(ss->control);
        free(ss->pending.data);
        free(ss->pose);
        free(ss->trace);
        free(ss->rx);
        ss->owner = NULL;
        return 0;
    case LWS_CALLBACK_EVENT_WAIT_CANCELLED:
        return 0;
    default:
        return 0;
    }
}

static const struct lws_protocols protocols[] = {
    {"bvhd.v1", on_event, sizeof(session), 4096, 0, NULL, 0},
    {NULL, NULL, 0, 0, 0, NULL, 0},
};

/* ======================================================================
 * thread and lifetime
 * ====================================================================== */

static void *service(void *arg)
{
    stream *st = arg;
    while (!atomic_load(&st->stopping))
        if (lws_service(st->context, 0) < 0)
            break;
    return NULL;
}

int stream_start(const config *cfg, store *clips, metrics *stats, stream **stream_out,
                 bvhd_error *err)
{
    *stream_out = NULL;
    stream *st = calloc(1, sizeof *st);
    if (st == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    st->cfg = cfg;
    st->clips = clips;
    st->stats = stats;
    pthread_mutex_init(&st->sessions_lock, NULL);
    lws_set_log_level(LLL_ERR, NULL);
    int idle = cfg->ws_idle_timeout_s;
    st->retry.secs_since_valid_ping = (uint16_t)(idle / 2 > 0 ? (idle / 2 < 30 ? idle / 2 : 30) : 1);
    st->retry.secs_since_valid_hangup = (uint16_t)(idle > 0xffff ? 0xffff : idle);
    struct lws_context_creation_info info;
    memset(&info, 0, sizeof info);
    info.port = cfg->ws_port;
    info.iface = strcmp(cfg->bind, "localhost") == 0 ? "127.0.0.1" : cfg->bind;
    info.protocols = protocols;
    info.user = st;
    info.options = LWS_SERVER_OPTION_VALIDATE_UTF8;
    /* an IPv4 bind address is only honoured with IPv6 off */
    const char *bind_address = strcmp(cfg->bind, "localhost") == 0 ? "127.0.0.1" : cfg->bind;
    if (strchr(bind_address, ':') == NULL)
        info.options |= LWS_SERVER_OPTION_DISABLE_IPV6;
    info.retry_and_idle_policy = &st->retry;
    info.ka_time = 0;
    info.max_http_header_pool = 64;
    info.fd_limit_per_thread = (unsigned int)cfg->ws_max_clients + 64;
    st->context = lws_create_context(&info);
    if (st->context == NULL) {
        pthread_mutex_destroy(&st->sessions_lock);
        free(st);
        return bvhd_error_set(err, BVHD_E_IO, 0, 0, "cannot listen for WebSocket on %s port %d",
                              cfg->bind, cfg->ws_port);
    }
    struct lws_vhost *vhost = lws_get_vhost_by_name(st->context, "default");
    st->port = vhost ? lws_get_vhost_listen_port(vhost) : cfg->ws_port;
    if (pthread_create(&st->thread, NULL, service, st)) {
        lws_context_destroy(st->context);
        pthread_mutex_destroy(&st->sessions_lock);
        free(st);
        return bvhd_error_set(err, BVHD_E_INTERNAL, 0, 0, "cannot start the stream thread");
    }
    *stream_out = st;
    return 0;
}

int stream_port(const stream *s)
{
    return s->port;
}

void stream_stop(stream *st)
{
    if (st == NULL)
        return;
    atomic_store(&st->stopping, true);
    lws_cancel_service(st->context);
    pthread_join(st->thread, NULL);
    lws_context_destroy(st->context); /* closes every connection (LWS_CALLBACK_CLOSED) */
    pthread_mutex_destroy(&st->sessions_lock);
    free(st->sessions);
    free(st);
}

/* Append one per-client metric family (HELP, TYPE and a line per client). */
static void append_family(char **text, size_t *length, size_t *capacity, const char *header,
                          const char *name, stream *st, bool dropped)
{
    size_t need = strlen(header) + 1;
    for (int pass = 0; pass < 2; pass++) {
        if (pass == 1) {
            if (*length + need + 1 > *capacity) {
                size_t grown_capacity = (*length + need + 1) * 2;
                char *grown = realloc(*text, grown_capacity);
                if (grown == NULL)
                    return;
                *text = grown;
                *capacity = grown_capacity;
            }
            *length += (size_t)snprintf(*text + *length, *capacity - *length, "%s", header);
        }
        for (size_t i = 0; i < st->session_count && i < MAX_SESSIONS_LISTED; i++) {
            session *ss = st->sessions[i];
            unsigned long value = atomic_load_explicit(dropped ? &ss->frames_dropped : &ss->frames_sent,
                                                       memory_order_relaxed);
            char line[128];
            int n = snprintf(line, sizeof line, "%s{client=\"%lu\"} %lu\n", name, ss->id, value);
            if (n < 0)
                continue;
            if (pass == 0)
                need += (size_t)n;
            else
                *length += (size_t)snprintf(*text + *length, *capacity - *length, "%s", line);
        }
    }
}

char *stream_client_metrics(void *arg)
{
    stream *st = arg;
    size_t capacity = 1024, length = 0;
    char *text = malloc(capacity);
    if (text == NULL)
        return NULL;
    text[0] = '\0';
    pthread_mutex_lock(&st->sessions_lock);
    append_family(&text, &length, &capacity,
                  "# HELP bvhd_websocket_client_frames_dropped Frames replaced or skipped before this "
                  "client took them.\n# TYPE bvhd_websocket_client_frames_dropped counter\n",
                  "bvhd_websocket_client_frames_dropped", st, true);
    append_family(&text, &length, &capacity,
                  "# HELP bvhd_websocket_client_frames_sent Frames written to this client.\n"
                  "# TYPE bvhd_websocket_client_frames_sent counter\n",
                  "bvhd_websocket_client_frames_sent", st, false);
    pthread_mutex_unlock(&st->sessions_lock);
    return text;
}
