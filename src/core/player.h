/* player.h - the playback clock of a stream subscription: which clip time
 * to show, and when the next frame is due.
 *
 * Plain data and pure functions: the player never reads a clock, does no
 * I/O and never allocates. The caller passes the clocks into every call:
 *   - `now`: MONOTONIC seconds (CLOCK_MONOTONIC), for the schedule and the
 *     clip time of a normal subscription;
 *   - `realtime`: WALL-CLOCK seconds since the Unix epoch
 *     (CLOCK_REALTIME), used only by a live player; others ignore it.
 * CLIP TIME t is seconds into the clip: frame f sits at f · frame_time_s.
 * Every clip time a player reports is placed by sample_locate (sample.h),
 * the one wrap and clamp of the code base: in [0, duration) when looping,
 * in [0, last frame] = [0, (frame_count - 1) · frame_time_s] otherwise.
 *
 * The clock (docs/STREAM.md, Timing):
 *   - clip time at `now`: t = anchor_t + (now - anchor_mono) · speed, or
 *     anchor_t while paused. anchor_t is always a placed clip time.
 *   - schedule: frame k shows the clip time of schedule_start + k / fps
 *     (its nominal time), computed from k (never by adding intervals), so
 *     it does not drift, and not of the moment it is built, so a late frame
 *     is late but shows the right pose. pause, resume, seek and speed
 *     restart the count (k = 0 due at once).
 *   - ticks: frame 0 is due at once; frame k >= 1 at tick
 *     floor(schedule_start · fps + PLAYER_TICK_LATE) + k, the ticks being
 *     the multiples of 1 / fps of the monotonic clock. So every
 *     player at the same fps is due at the same instants, whenever it
 *     started, and a server sends all of them in one batch per tick
 *     instead of one batch per start phase; in exchange a frame is due up
 *     to 3/4 of a frame interval before its nominal time or 1/4 after it
 *     (early rather than late: a client that has a pose before its moment
 *     shows it on time; and frame 1 comes at least 1/4 of an interval
 *     after frame 0, time for frame 0 to leave first).
 *   - a schedule more than one frame interval behind skips to the frame due
 *     now instead of bursting (player_catch_up reports how many it skipped).
 *   - live: the frame shown at realtime u is floor(u / frame_time_s) mod
 *     frame_count, due at each frame boundary of the real-time clock; every
 *     live player of a clip shows the same frame at the same moment. A
 *     boundary counts as passed PLAYER_LIVE_EARLY_FRAMES before it (33 µs
 *     at 30 fps), so a timer that fires a hair early, or a real-time clock
 *     slewed by NTP since the timer was armed, still shows the new frame
 *     instead of repeating the old one and then bursting.
 *   - loop == false: the tick that reaches the last frame (speed > 0) or
 *     frame 0 (speed < 0) ends playback: the player pauses there, ended.
 *
 * THE FRAME GRID: every clip time a player shows lies on the grid
 * k · grid_s of clip time from the start of the clip (k = 0, 1, ...), with
 * grid_s = |speed| / fps (1 / fps while the speed is 0; the clip's frame
 * time when live). Seeks, pauses and speed changes snap to the nearest grid
 * point (a speed change to its new grid); looping, a grid point at or past
 * the duration is 0, and not looping, a grid point past the last frame
 * shows the last frame. So every player of a clip with the same grid_s and
 * loop shows the same poses at the same k (player_frame.grid), and a
 * server can encode each once for all of them (src/server/grid.h).
 *
 * A frame whose position is within 1e-6 of a whole frame is that frame
 * exactly (exact = true, t = frame · frame_time_s): the caller can serve a
 * cached frame. When looping, a position a hair below frame_count is
 * frame 0 at t 0.
 *
 * Typical use (a timer per subscription):
 *   player_init(&p, clip->frame_time_s, clip->frame_count, &options, now, &err);
 *   arm(player_next_due(&p, now, realtime));        // 0: frame 0 at once
 *   on timer: if (!p.paused) { player_tick(&p, now, realtime, &f); show(f);
 *                              if (f.ended) send "end" with t = f.t after it; }
 *             dropped += player_catch_up(&p, now);
 *             arm(player_next_due(&p, now, realtime));
 *   ack of pause/resume/seek/speed: paused = p.paused, t = player_time(&p, now).
 *
 * The struct is public so a session can embed it; treat its fields as
 * read-only and change them only through these functions. One player is
 * used by one thread at a time.
 */
#ifndef BVHD_CORE_PLAYER_H
#define BVHD_CORE_PLAYER_H

#include <stdbool.h>

#include "error.h"

#define PLAYER_MIN_FPS 0.1         /* frames per second a subscription may ask for */
#define PLAYER_MAX_FPS 240.0
#define PLAYER_MAX_SPEED 16.0      /* |speed|, clip seconds per second */
#define PLAYER_MAX_DELAY_S 60.0    /* player_next_due never answers more */
#define PLAYER_EXACT_FRAMES 1e-6   /* snap distance to a whole frame, in frames */
#define PLAYER_LIVE_EARLY_FRAMES 1e-3 /* a live frame starts this early, in frames */
#define PLAYER_TICK_LATE 0.25      /* a frame is due at most this late, in frame intervals */

/* Options of player_init. Start from player_options_default(); a
 * zero-initialised struct means: the clip's own fps, speed 0 (holding the
 * pose), from 0, no loop, not live. */
typedef struct {
    double fps;      /* frames per second, PLAYER_MIN_FPS … PLAYER_MAX_FPS; 0: the
                      * clip's own (1 / frame_time_s), brought into that range */
    double speed;    /* clip seconds per second, [-PLAYER_MAX_SPEED, PLAYER_MAX_SPEED];
                      * negative plays backwards, 0 holds the pose */
    double from_t;   /* clip time to start at, seconds, any finite number (placed) */
    bool loop;       /* wrap at the duration, else clamp and end */
    bool live;       /* follow the clip's shared real-time channel: fps becomes the
                      * clip's own, speed 1, loop on; from_t is not used */
} player_options;

typedef struct {
    /* the clip */
    double frame_time_s;
    int frame_count;
    /* the subscription */
    double fps, speed;
    double grid_s;                /* the grid step, clip seconds (see THE FRAME GRID) */
    bool loop, live;
    bool paused;
    bool ended;                   /* paused by reaching the end (loop == false) */
    /* clip time t = anchor_t + (now - anchor_mono) · speed while playing */
    double anchor_t, anchor_mono;
    /* frame k shows the clip time of schedule_start + k / fps (monotonic
     * seconds) and, k >= 1, is due at (schedule_tick + k) / fps */
    double schedule_start;
    double schedule_tick;         /* a whole number: floor(schedule_start · fps + PLAYER_TICK_LATE) */
    long long k;
} player;

/* One frame to show. */
typedef struct {
    double t;          /* clip time, seconds, placed (wrapped or clamped) */
    int frame;         /* the clip frame at or just before t, 0 … frame_count - 1 */
    double position;   /* fractional frame index, frame <= position < frame + 1 */
    bool exact;        /* position == frame (snapped within PLAYER_EXACT_FRAMES) */
    long long grid;    /* k: t is grid point k (min(k · grid_s, last frame) when not
                        * looping); live: the frame */
    bool live;         /* shown by a live player */
    bool ended;        /* this frame ended playback: send "end" (t) after it */
} player_frame;

/* fps 0 (the clip's own), speed 1, from 0, loop on, not live: the
 * protocol's defaults for `subscribe`. */
player_options player_options_default(void);

/* Start playback of a clip of frame_count frames frame_time_s seconds
 * apart at monotonic time `now`, playing (not paused), frame 0 of the
 * schedule due at once. Returns 0, or BVHD_E_ARGUMENT (message in err)
 * for a clip without frames, a frame time that is not finite and positive,
 * or an option out of its range (also when live, which then ignores it);
 * *p is then zeroed. */
int player_init(player *p, double frame_time_s, int frame_count, const player_options *o,
                double now, bvhd_error *err);

/* Seconds from `now` until the next frame is due: >= 0 (0 when it is due
 * or overdue), at most PLAYER_MAX_DELAY_S; PLAYER_MAX_DELAY_S while paused
 * (no frame is due). Live: until the next frame boundary of `realtime`.
 * Does not skip: call player_catch_up first when the schedule may have
 * fallen behind (the delay is 0 either way, only k differs). */
double player_next_due(const player *p, double now, double realtime);

/* When the frame due next was due more than one frame interval before
 * `now`, move k to the frame due now (the last one whose due time is not
 * after now) and return how many frames were skipped (the caller counts
 * them as dropped); else 0. 0 for a paused or live player. */
long long player_catch_up(player *p, double now);

/* The frame due next, then advance the schedule (k + 1). Not live: the clip
 * time of frame k's due time (`now` is only the moment an end is anchored
 * at), whenever the call comes; live: the frame of `realtime`. When playback
 * is not looping and this frame reaches the last frame (speed > 0) or 0
 * (speed < 0), the frame is that end frame exactly, out->ended is set, and
 * the player is ended and paused there (player_time then gives out->t, the
 * "end" message's t). A paused player returns its held frame and does not
 * advance. */
void player_tick(player *p, double now, double realtime, player_frame *out);

/* The frame the player shows at `now` without changing it: the held frame
 * while paused, the clip time of `now` while playing (not of a due time),
 * the frame of `realtime` when live. out->ended is false. */
void player_state(const player *p, double now, double realtime, player_frame *out);

/* Clip time of the state at `now`, placed exactly as the frame that would
 * show it (player_state's t): what an ack reports. Not for a live player,
 * whose clip time follows realtime (use player_state); it returns 0 then. */
double player_time(const player *p, double now);

/* Controls. Each returns 0, or BVHD_E_ARGUMENT (message in err) on a live
 * player ("a live subscription follows the shared clock") or for a value
 * out of range, and then leaves the player unchanged. Each restarts the
 * schedule from `now` where it says so. */

/* Hold the clip time of `now`. Already paused: no change. */
int player_pause(player *p, double now, bvhd_error *err);

/* Play on from the held clip time; clears ended; restarts the schedule.
 * Not paused: no change. At the end of a non-looping clip the next tick
 * ends it again at once (seek first to play it again). */
int player_resume(player *p, double now, bvhd_error *err);

/* Jump to clip time t (any finite number, placed: wrapped or clamped, then
 * snapped to the nearest grid point);
 * clears ended, keeps paused as it is, restarts the schedule. */
int player_seek_time(player *p, double t, double now, bvhd_error *err);

/* Jump to frame `frame` (any integer, placed like a time): the clip time
 * frame · frame_time_s exactly, whatever the printed frame time. */
int player_seek_frame(player *p, long long frame, double now, bvhd_error *err);

/* Change the speed, keeping the clip time of `now`; restarts the schedule.
 * The value must be finite and within [-PLAYER_MAX_SPEED, PLAYER_MAX_SPEED]. */
int player_set_speed(player *p, double speed, double now, bvhd_error *err);

/* The clip was replaced under the subscription (a re-upload) by one of
 * frame_count frames frame_time_s apart: keep the clip time of `now`
 * (placed in the new clip: wrapped, or clamped to its last frame), the
 * paused/ended state and the schedule (k and its start: no frame is
 * skipped or repeated). A live player takes the new clip's fps. Returns 0,
 * or BVHD_E_ARGUMENT for a clip without frames or a bad frame time, and
 * then leaves the player unchanged. */
int player_rebind(player *p, double frame_time_s, int frame_count, double now, bvhd_error *err);

#endif
