/* session.h - the stream protocol of one connection, without sockets.
 *
 * A session is the state of one WebSocket connection: its subscription (a
 * player and a binding), its IK goal, and the format of its frames. It
 * reads client messages (decoded by api/request.c) through a table of
 * message handlers, builds frames (wire.c) when its timer fires, or takes
 * them from the grid it shares with other sessions (grid.h), and
 * talks to the connection only through the session_io callbacks, so
 * tests/api/test_session.c drives it with a fake clock and fake output.
 * stream.c (libwebsockets) supplies the real ones.
 *
 * Clocks: `now` is monotonic seconds, `realtime` wall-clock seconds since
 * the epoch (live channels); the caller passes both into every call.
 */
#ifndef BVHD_SERVER_SESSION_H
#define BVHD_SERVER_SESSION_H

#include <stdbool.h>
#include <stddef.h>

#include "api/ik_run.h"
#include "api/request.h"
#include "core/player.h"
#include "core/vmc_pose.h"
#include "server/binding.h"
#include "server/grid.h"
#include "server/store.h"

/* What a session asks of its connection. `cls` is session_io.cls. */
typedef struct {
    void *cls;
    /* Queue a control message (JSON text, `length` bytes; copied): never
     * dropped. `after_frame`: send it only once the waiting frame (if any)
     * has been written ("end" follows the last frame on the wire). */
    void (*send_control)(void *cls, const char *text, size_t length, bool after_frame);
    /* Make `frame` the one waiting frame, replacing a waiting one: the
     * connection takes a reference (grid_frame_retain) and lets it go once
     * written or replaced. The frame may be shared with other connections
     * (a grid's) and must not be changed. */
    void (*send_frame)(void *cls, grid_frame *frame);
    /* Call session_on_timer() in `delay_s` seconds (>= 0), replacing any
     * earlier request; a negative delay cancels. */
    void (*schedule)(void *cls, double delay_s);
    /* `count` frames were skipped by a schedule that fell behind. */
    void (*dropped)(void *cls, long long count);
    /* The subscription ended (replaced, its clip deleted): drop its waiting
     * frame, and send at once what was waiting for that frame, so nothing
     * of it follows what comes next. */
    void (*ended)(void *cls);
} session_io;

/* Where a session's VMC mirror goes (src/server/vmc.c: liblo; tests: a
 * recorder). open makes a sink for "HOST:PORT", send gives it one frame
 * (time_s: seconds since the mirror started), close frees it. Errors as
 * bvhd_error, 0 on success. */
typedef struct {
    int (*open)(const char *target, void **sink_out, bvhd_error *err);
    int (*send)(void *sink, const vmc_frame *frame, double time_s, bvhd_error *err);
    void (*close)(void *sink);
} session_vmc_ops;

enum { SESSION_VMC_TARGET_MAX = 256 };

/* The operator's VMC settings: the output and the allowlist (config
 * key vmc_targets: exact "HOST:PORT" strings; none = VMC off). */
typedef struct {
    const session_vmc_ops *ops;                     /* NULL: VMC off */
    const char (*targets)[SESSION_VMC_TARGET_MAX];  /* target_count strings */
    int target_count;
} session_vmc;

/* What each frame reads comes first, in a few cache lines; the fields that
 * only messages touch (the clip id, the VMC target) come last. With
 * thousands of streams a batch reads each session once per frame, so
 * spreading the first over the struct cost a cache and TLB miss per line. */
typedef struct {
    store *clips;
    int json_precision;
    session_io io;

    bool subscribed;
    unsigned long store_seen;   /* store_generation when the binding was last current; 0: look */
    bool binary;
    int binary_version;
    player play;
    binding bound;
    bool ik_on;                 /* `*goal` applies (bound.plan is its resolution) */

    grid_cache *grids;          /* shared frames (session_set_grid); NULL: none */
    grid *grid;                 /* the grid of the subscription, when shared */
    grid_frame *own[2];         /* this session's frames (IK): one may wait unwritten */

    session_vmc vmc;            /* the operator's settings (session_set_vmc) */
    void *vmc_sink;             /* the mirror's destination; NULL: not mirroring */
    double vmc_metres_per_unit; /* asked for; <= 0: the rig taken as 1.7 m tall */
    vmc_pose_plan *vmc_plan;    /* on the bound clip */
    double vmc_started, vmc_last_sent;
    bool vmc_send_failed;       /* the first failure was reported */

    char clip_id[API_ID_MAX + 1];
    char vmc_to[SESSION_VMC_TARGET_MAX];
    ik_goal *goal;              /* the last ik message's (12.6 kB: allocated by the first) */
} session;

/* A new session on `clips`: nothing subscribed. */
void session_init(session *ss, store *clips, int json_precision, const session_io *io);

/* Allow VMC mirroring ({"type":"vmc"}) to the settings' targets, through
 * its ops. Without this call every vmc message is refused. The targets
 * must outlive the session. */
void session_set_vmc(session *ss, const session_vmc *vmc);

/* Share the frames of subscriptions without IK with every session of the
 * same grid through `grids` (which must outlive the session). Without this
 * call every session encodes its own frames. */
void session_set_grid(session *ss, grid_cache *grids);

/* End the subscription and free everything the session holds. */
void session_fini(session *ss);

/* The hello message of a new connection: {"type":"hello","server",
 * "version","protocol","clips":[ids]} sent through io. */
void session_hello(session *ss);

/* One complete text message from the client. */
void session_on_message(session *ss, const char *text, size_t length, double now,
                        double realtime);

/* A message that is not text (binary) from the client: refused. */
void session_on_binary(session *ss);

/* The timer asked for with io.schedule fired. */
void session_on_timer(session *ss, double now, double realtime);

#endif
