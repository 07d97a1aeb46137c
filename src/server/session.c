/* session.c - the stream protocol of one connection, free of sockets.
 *
 * Layers: replies (control messages, all built with jansson) → the VMC
 * mirror (plan, sink, stop) → following the clip (deleted, replaced: one
 * rebind) → frames (player → binding → wire, and the VMC bundle) → the
 * message handlers and their table.
 */
#include "server/session.h"

#include <jansson.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/errors.h"
#include "api/version.h"
#include "api/wire.h"

/* Seconds between looks at the clip while no frame is due (paused, ended):
 * a deleted clip still ends the subscription. */
static const double WATCH_S = 0.5;

/* ======================================================================
 * replies
 * ====================================================================== */

static void send_value(session *ss, json_t *value, bool after_frame)
{
    char *text = value ? json_dumps(value, JSON_COMPACT | JSON_REAL_PRECISION(ss->json_precision))
                       : NULL;
    json_decref(value);
    if (text)
        ss->io.send_control(ss->io.cls, text, strlen(text), after_frame);
    free(text);
}

static void send_error(session *ss, api_code code, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
static void send_error(session *ss, api_code code, const char *format, ...)
{
    api_error err = {0};
    va_list args;
    va_start(args, format);
    api_vfail(&err, code, format, args);
    va_end(args);
    send_value(ss, json_pack("{s:s, s:s, s:s}", "type", "error", "code", api_code_name(code),
                             "message", err.message), false);
}

static void send_core_error(session *ss, const char *prefix, const bvhd_error *err)
{
    send_error(ss, api_code_from_core(err->code), "%s%s", prefix, err->message);
}

static void send_ack(session *ss, const char *of, double now)
{
    send_value(ss, json_pack("{s:s, s:s, s:s, s:b, s:f, s:f}", "type", "ack", "of", of, "clip",
                             ss->clip_id, "paused", ss->play.paused, "t",
                             player_time(&ss->play, now), "speed", ss->play.speed), false);
}

void session_hello(session *ss)
{
    size_t count;
    store_entry **list = store_list(ss->clips, &count);
    json_t *ids = json_array();
    for (size_t i = 0; i < count; i++) {
        json_array_append_new(ids, json_string(list[i]->id));
        store_entry_release(list[i]);
    }
    free(list);
    send_value(ss, json_pack("{s:s, s:s, s:s, s:s, s:o}", "type", "hello", "server", "bvhd",
                             "version", BVHD_VERSION, "protocol", "bvhd.v1", "clips", ids), false);
}

/* ======================================================================
 * the VMC mirror
 * ====================================================================== */

void session_set_vmc(session *ss, const session_vmc *vmc)
{
    ss->vmc = *vmc;
}

static void vmc_stop(session *ss)
{
    if (ss->vmc_sink)
        ss->vmc.ops->close(ss->vmc_sink);
    ss->vmc_sink = NULL;
    free(ss->vmc_plan);
    ss->vmc_plan = NULL;
    ss->vmc_to[0] = '\0';
}

/* Plan the conversion of the bound clip (a new one after a rebind).
 * Returns 0 or the core's code with err filled. */
static int vmc_plan_bound(session *ss, bvhd_error *err)
{
    vmc_pose_plan *plan = malloc(sizeof *plan);
    if (plan == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    int rc = vmc_pose_plan_build(ss->bound.entry->clip, ss->vmc_metres_per_unit, plan, err);
    if (rc) {
        free(plan);
        return rc;
    }
    free(ss->vmc_plan);
    ss->vmc_plan = plan;
    return 0;
}

/* Send the pose as one VMC bundle: every timer frame (the subscription's
 * fps), and a paused pose (seek, ik) only when a frame time has passed
 * since the last bundle, so the rate never exceeds the fps. */
static void vmc_emit(session *ss, const double *positions, const double *orientations,
                     double now, bool from_timer)
{
    if (ss->vmc_sink == NULL || ss->vmc_plan == NULL)
        return;
    if (!from_timer && now - ss->vmc_last_sent < 1.0 / ss->play.fps)
        return;
    vmc_frame frame;
    vmc_pose_frame(ss->vmc_plan, positions, orientations, &frame);
    bvhd_error err = {0};
    if (ss->vmc.ops->send(ss->vmc_sink, &frame, now - ss->vmc_started, &err)) {
        if (!ss->vmc_send_failed)
            send_core_error(ss, "vmc: ", &err); /* reported once; sending goes on */
        ss->vmc_send_failed = true;
    }
    ss->vmc_last_sent = now;
}

/* ======================================================================
 * the subscription and its clip
 * ====================================================================== */

void session_init(session *ss, store *clips, int json_precision, const session_io *io)
{
    memset(ss, 0, sizeof *ss);
    ss->clips = clips;
    ss->json_precision = json_precision;
    ss->io = *io;
}

void session_set_grid(session *ss, grid_cache *grids)
{
    ss->grids = grids;
}

static void end_subscription(session *ss)
{
    ss->store_seen = 0;
    grid_release(ss->grid);
    ss->grid = NULL;
    vmc_stop(ss); /* a mirror belongs to its subscription */
    ss->io.schedule(ss->io.cls, -1.0);
    if (ss->subscribed)
        ss->io.ended(ss->io.cls);
    ss->subscribed = false;
    ss->ik_on = false;
    binding_fini(&ss->bound);
}

void session_fini(session *ss)
{
    end_subscription(ss);
    for (int i = 0; i < 2; i++) {
        grid_frame_release(ss->own[i]);
        ss->own[i] = NULL;
    }
    free(ss->goal);
    ss->goal = NULL;
}

static void ik_off(session *ss)
{
    ss->ik_on = false;
    binding_set_goal(&ss->bound, NULL, NULL);
}

/* Make sure the binding holds the clip's current entry: end the
 * subscription when the clip was deleted, rebind (and re-resolve IK) when
 * it was replaced. False when the subscription ended. With no publish or
 * remove since the binding was last found current, it still is: no lookup
 * (which takes the store's lock and a reference, lines every stream thread
 * and the HTTP threads write: 3 % of the stream thread's CPU per frame). */
static bool follow_clip(session *ss, double now)
{
    unsigned long generation = store_generation(ss->clips); /* read before the lookup */
    if (generation == ss->store_seen)
        return true;
    store_entry *current = store_get(ss->clips, ss->clip_id);
    if (current == NULL) {
        send_error(ss, API_E_CLIP_DELETED, "clip '%s' was deleted; the stream has ended",
                   ss->clip_id);
        end_subscription(ss);
        return false;
    }
    if (current == ss->bound.entry) {
        store_entry_release(current);
        ss->store_seen = generation;
        return true;
    }
    const bvh_clip *clip = current->clip;
    bvhd_error err = {0};
    if (player_rebind(&ss->play, clip->frame_time_s, clip->frame_count, now, &err)) {
        store_entry_release(current);
        send_error(ss, API_E_BAD_ARGUMENT, "clip '%s' was replaced by one without frames; the "
                   "stream has ended", ss->clip_id);
        end_subscription(ss);
        return false;
    }
    int rc = binding_rebind(&ss->bound, current, ss->ik_on ? ss->goal : NULL, &err);
    if (rc == BVHD_E_NOMEM) {
        send_error(ss, API_E_NO_MEMORY, "out of memory; the stream has ended");
        end_subscription(ss);
        return false;
    }
    if (rc) {
        ss->ik_on = false;
        send_core_error(ss, "ik is off: the clip was replaced: ", &err);
    }
    if (ss->vmc_sink && vmc_plan_bound(ss, &err)) {
        vmc_stop(ss);
        send_core_error(ss, "vmc is off: the clip was replaced: ", &err);
    }
    ss->store_seen = generation;
    return true;
}

/* ======================================================================
 * frames
 * ====================================================================== */

/* One of the session's own frames with room for `need` bytes that no
 * connection holds (at most one of the two waits to be written), or NULL. */
static grid_frame *own_frame(session *ss, size_t need)
{
    for (int i = 0; i < 2; i++) {
        grid_frame *f = ss->own[i];
        if (f && f->references > 1)
            continue; /* waiting in the connection */
        if (f == NULL || f->capacity < need) {
            grid_frame_release(f);
            ss->own[i] = f = grid_frame_new(need + 1024);
        }
        return f;
    }
    return NULL;
}

/* The grid this subscription shares (on its entry, grid step, loop, live
 * and format), acquired again when one of them changed; NULL: none. */
static grid *shared_grid(session *ss)
{
    if (ss->grids == NULL)
        return NULL;
    grid_key key = {ss->bound.entry, ss->play.grid_s, ss->play.loop, ss->play.live,
                    ss->binary ? ss->binary_version : 0};
    if (ss->grid && grid_is(ss->grid, &key))
        return ss->grid;
    grid_release(ss->grid);
    ss->grid = grid_acquire(ss->grids, &key);
    return ss->grid;
}

/* Encode the frame into one of the session's own frames and send it. */
static void send_own(session *ss, const wire_stream_head *head, const wire_pose *pose)
{
    size_t need = ss->binary ? wire_bvhs(ss->binary_version, head, pose, NULL, 0)
                             : wire_stream_json(head, NULL, 0, pose, ss->json_precision, NULL, 0);
    grid_frame *out = need ? own_frame(ss, need) : NULL;
    if (out == NULL)
        return;
    size_t length = ss->binary ? wire_bvhs(ss->binary_version, head, pose, out->bytes,
                                           out->capacity)
                               : wire_stream_json(head, NULL, 0, pose, ss->json_precision,
                                                  (char *)out->bytes, out->capacity);
    if (length == 0 || length > out->capacity)
        return;
    out->length = length;
    out->binary = ss->binary;
    ss->io.send_frame(ss->io.cls, out);
}

/* Send the frame of the player's `frame` on the bound clip: the grid's
 * shared message without IK, else one encoded for this session; and its
 * VMC bundle when mirroring. */
static void emit(session *ss, const player_frame *frame, double now, bool from_timer)
{
    bool with_ik = ss->ik_on && ss->bound.plan != NULL;
    grid *shared = with_ik ? NULL : shared_grid(ss);
    grid_frame *cached = shared ? grid_frame_at(shared, frame) : NULL;
    if (cached) {
        ss->io.send_frame(ss->io.cls, cached);
        if (ss->vmc_sink == NULL)
            return;
    }
    const bvh_clip *clip = ss->bound.entry->clip;
    const double *positions, *orientations;
    ik_result ik = {0};
    bvhd_error err = {0};
    if (binding_pose(&ss->bound, frame, &positions, &orientations, &ik, &err)) {
        send_core_error(ss, "ik is off: ", &err);
        ik_off(ss);
        with_ik = false;
    }
    vmc_emit(ss, positions, orientations, now, from_timer);
    if (cached)
        return;
    wire_stream_head head = {.clip_id = ss->clip_id, .t = frame->t, .live = frame->live,
                             .ik = with_ik, .ik_reached = ik.reached, .ik_error = ik.error,
                             .ik_iterations = ik.iterations, .ik_trace = ik.trace};
    wire_pose pose = {.clip = clip, .frame = frame->frame, .time_s = frame->t,
                      .positions = positions, .orientations = orientations};
    send_own(ss, &head, &pose);
}

/* While paused, show the pose of the state now (after seek, ik, ik_clear). */
static void emit_state(session *ss, double now, double realtime)
{
    if (!ss->subscribed || !ss->play.paused)
        return;
    player_frame frame;
    player_state(&ss->play, now, realtime, &frame);
    emit(ss, &frame, now, false);
}

static void schedule_next(session *ss, double now, double realtime)
{
    if (ss->play.paused) {
        ss->io.schedule(ss->io.cls, WATCH_S);
        return;
    }
    long long skipped = player_catch_up(&ss->play, now);
    if (skipped > 0)
        ss->io.dropped(ss->io.cls, skipped);
    ss->io.schedule(ss->io.cls, player_next_due(&ss->play, now, realtime));
}

void session_on_timer(session *ss, double now, double realtime)
{
    if (!ss->subscribed || !follow_clip(ss, now))
        return;
    if (!ss->play.paused) {
        player_frame frame;
        player_tick(&ss->play, now, realtime, &frame);
        emit(ss, &frame, now, true);
        if (frame.ended)
            send_value(ss, json_pack("{s:s, s:f}", "type", "end", "t", frame.t), true);
    }
    if (ss->subscribed)
        schedule_next(ss, now, realtime);
}

/* ======================================================================
 * client messages
 * ====================================================================== */

typedef void (*message_handler)(session *ss, const api_message *m, double now, double realtime);

static void on_subscribe(session *ss, const api_message *m, double now, double realtime)
{
    const subscribe_request *s = &m->as.subscribe;
    store_entry *e = store_valid_id(s->clip) ? store_get(ss->clips, s->clip) : NULL;
    if (e == NULL) {
        send_error(ss, API_E_NOT_FOUND, "no clip '%.128s'", s->clip);
        return;
    }
    player_options options = player_options_default();
    if (s->has_fps)
        options.fps = s->fps;
    options.speed = s->speed;
    options.from_t = s->from;
    options.loop = s->loop;
    options.live = s->live;
    player fresh;
    bvhd_error err = {0};
    if (player_init(&fresh, e->clip->frame_time_s, e->clip->frame_count, &options, now, &err)) {
        store_entry_release(e);
        send_core_error(ss, "", &err);
        return;
    }
    end_subscription(ss); /* one subscription per connection: a new one replaces it */
    if (binding_rebind(&ss->bound, e, NULL, &err)) {
        send_core_error(ss, "", &err);
        return;
    }
    snprintf(ss->clip_id, sizeof ss->clip_id, "%s", s->clip);
    ss->play = fresh;
    ss->subscribed = true;
    ss->binary = s->binary;
    ss->binary_version = s->binary_version;
    json_t *reply = json_pack("{s:s, s:s, s:f, s:b, s:s, s:i}", "type", "subscribed", "clip",
                              ss->clip_id, "fps", ss->play.fps, "live", ss->play.live, "format",
                              ss->binary ? "binary" : "json", "joints",
                              ss->bound.entry->clip->joint_count);
    if (reply && ss->binary)
        json_object_set_new(reply, "binary_version", json_integer(ss->binary_version));
    send_value(ss, reply, false);
    schedule_next(ss, now, realtime);
}

static void on_ik(session *ss, const api_message *m, double now, double realtime)
{
    bvhd_error err = {0};
    /* held apart: most streams never ask for IK, and a goal is 12.6 kB */
    if (ss->goal == NULL && (ss->goal = malloc(sizeof *ss->goal)) == NULL) {
        send_error(ss, API_E_NO_MEMORY, "out of memory");
        return;
    }
    if (binding_set_goal(&ss->bound, &m->as.ik, &err)) {
        send_core_error(ss, "", &err); /* the IK in use, if any, goes on */
        return;
    }
    *ss->goal = m->as.ik;
    ss->ik_on = true;
    emit_state(ss, now, realtime); /* show the new pose even while paused */
}

static void on_ik_clear(session *ss, const api_message *m, double now, double realtime)
{
    (void)m;
    ik_off(ss);
    emit_state(ss, now, realtime); /* show the motion's own pose again */
    send_value(ss, json_pack("{s:s, s:s}", "type", "ack", "of", "ik_clear"), false);
}

static void on_ping(session *ss, const api_message *m, double now, double realtime)
{
    (void)m;
    (void)now;
    (void)realtime;
    send_value(ss, json_pack("{s:s}", "type", "pong"), false);
}

/* {"type":"vmc","to":"HOST:PORT"}: mirror the subscription to a VMC
 * receiver on the operator's allowlist; "to": null stops. */
static void on_vmc(session *ss, const api_message *m, double now, double realtime)
{
    const vmc_request *v = &m->as.vmc;
    if (v->stop) {
        vmc_stop(ss);
        send_value(ss, json_pack("{s:s, s:s, s:n}", "type", "ack", "of", "vmc", "to"), false);
        return;
    }
    bool allowed = false;
    for (int i = 0; ss->vmc.ops && i < ss->vmc.target_count && !allowed; i++)
        allowed = strcmp(ss->vmc.targets[i], v->to) == 0;
    if (ss->vmc.ops == NULL || ss->vmc.target_count == 0) {
        send_error(ss, API_E_FORBIDDEN,
                   "VMC output is off on this server: its config key vmc_targets is empty");
        return;
    }
    if (!allowed) {
        send_error(ss, API_E_FORBIDDEN,
                   "'%.255s' is not in the server's vmc_targets (the VMC destinations its "
                   "operator allows)", v->to);
        return;
    }
    vmc_stop(ss); /* one mirror per subscription: a new one replaces it */
    ss->vmc_metres_per_unit = v->metres_per_unit;
    bvhd_error err = {0};
    if (vmc_plan_bound(ss, &err)) {
        send_core_error(ss, "vmc: ", &err);
        return;
    }
    if (ss->vmc.ops->open(v->to, &ss->vmc_sink, &err)) {
        ss->vmc_sink = NULL;
        vmc_stop(ss);
        send_core_error(ss, "vmc: ", &err);
        return;
    }
    snprintf(ss->vmc_to, sizeof ss->vmc_to, "%s", v->to);
    ss->vmc_started = now;
    ss->vmc_last_sent = -1e300;
    ss->vmc_send_failed = false;
    send_value(ss, json_pack("{s:s, s:s, s:s, s:i, s:f, s:f}", "type", "ack", "of", "vmc", "to",
                             ss->vmc_to, "bones", ss->vmc_plan->bone_count, "metres_per_unit",
                             ss->vmc_plan->metres_per_unit, "fps", ss->play.fps), false);
    emit_state(ss, now, realtime); /* a paused pose goes out at once */
}

/* pause, resume, seek and speed: a player control, then the ack of the
 * state it left (and the pose when paused, or a new schedule). */
static void on_control(session *ss, const api_message *m, double now, double realtime)
{
    bvhd_error err = {0};
    int rc = 0;
    switch (m->type) {
    case MSG_PAUSE: rc = player_pause(&ss->play, now, &err); break;
    case MSG_RESUME: rc = player_resume(&ss->play, now, &err); break;
    case MSG_SPEED: rc = player_set_speed(&ss->play, m->as.speed, now, &err); break;
    case MSG_SEEK:
        rc = m->as.seek.by_frame ? player_seek_frame(&ss->play, m->as.seek.frame, now, &err)
                                 : player_seek_time(&ss->play, m->as.seek.t, now, &err);
        break;
    default: rc = bvhd_error_set(&err, BVHD_E_INTERNAL, 0, 0, "not a control"); break;
    }
    if (rc) {
        send_core_error(ss, "", &err);
        return;
    }
    if (m->type == MSG_SEEK)
        emit_state(ss, now, realtime);
    send_ack(ss, api_message_type_name(m->type), now);
    schedule_next(ss, now, realtime);
}

/* The protocol, one row per message type. */
static const struct {
    api_message_type type;
    message_handler run;
    bool needs_subscription;
    bool on_live;                /* allowed on a live subscription */
} handlers[] = {
    {MSG_SUBSCRIBE, on_subscribe, false, true},
    {MSG_IK, on_ik, true, true},
    {MSG_IK_CLEAR, on_ik_clear, false, true},
    {MSG_PING, on_ping, false, true},
    {MSG_VMC, on_vmc, true, true},
    {MSG_PAUSE, on_control, true, false},
    {MSG_RESUME, on_control, true, false},
    {MSG_SEEK, on_control, true, false},
    {MSG_SPEED, on_control, true, false},
};

void session_on_message(session *ss, const char *text, size_t length, double now,
                        double realtime)
{
    api_message m;
    api_error err = {0};
    if (api_decode_message(text, length, &m, &err)) {
        send_error(ss, err.code, "%s", err.message);
        return;
    }
    for (size_t i = 0; i < sizeof handlers / sizeof handlers[0]; i++) {
        if (handlers[i].type != m.type)
            continue;
        const char *name = api_message_type_name(m.type);
        if (handlers[i].needs_subscription && !ss->subscribed)
            send_error(ss, API_E_BAD_ARGUMENT, "'%s' needs a subscription first", name);
        else if (!handlers[i].on_live && ss->play.live)
            send_error(ss, API_E_BAD_ARGUMENT,
                       "a live subscription follows the shared clock: '%s' does not apply", name);
        else if (!handlers[i].needs_subscription || follow_clip(ss, now))
            handlers[i].run(ss, &m, now, realtime);
        return;
    }
    send_error(ss, API_E_INTERNAL, "no handler for '%s'", api_message_type_name(m.type));
}

void session_on_binary(session *ss)
{
    send_error(ss, API_E_BAD_ARGUMENT, "messages to the server are JSON text");
}
