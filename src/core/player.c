/* player.c - the playback clock: clip time, schedule, end, live frames. */
#include "player.h"

#include <math.h>
#include <string.h>

#include "sample.h"

static const char LIVE_REFUSAL[] = "a live subscription follows the shared clock";

/* ======================================================================
 * placing a clip time
 * ====================================================================== */

/* The frame that shows clip time `raw` (not live): placed by
 * sample_locate, then put on the grid (k · grid_s from the start of the
 * clip; looping, a grid point at or past the duration is 0; not looping,
 * one past the last frame is the last frame), then snapped to a whole frame
 * within PLAYER_EXACT_FRAMES. */
static player_frame resolve(const player *p, double raw)
{
    player_frame f = {0};
    double position = 0.0;
    if (sample_locate(p->frame_time_s, p->frame_count, raw, p->loop, &position, NULL))
        position = 0.0; /* not reached: times stay finite and the clip valid */
    double k = floor(position * p->frame_time_s / p->grid_s + 0.5);
    double t = k * p->grid_s;
    double duration = p->frame_count * p->frame_time_s, last = duration - p->frame_time_s;
    if (p->loop && t > duration - 1e-9 * p->grid_s) {
        k = 0.0;
        t = 0.0;
    } else if (!p->loop && t > last) {
        t = last;
    }
    position = t / p->frame_time_s;
    double nearest = floor(position + 0.5);
    if (fabs(position - nearest) < PLAYER_EXACT_FRAMES) {
        if (nearest >= p->frame_count) /* looping, a hair below the duration: frame 0 */
            nearest = 0.0;
        position = nearest;
    }
    f.frame = (int)floor(position);
    if (f.frame >= p->frame_count)
        f.frame = p->frame_count - 1;
    f.position = position;
    f.exact = position == (double)f.frame;
    f.t = f.exact ? f.frame * p->frame_time_s : t;
    f.grid = (long long)k;
    return f;
}

/* The grid step of a player: |speed| / fps clip seconds (1 / fps while the
 * speed is 0), the clip's frame time when live. */
static double grid_step(const player *p)
{
    if (p->live)
        return p->frame_time_s;
    return (p->speed != 0.0 ? fabs(p->speed) : 1.0) / p->fps;
}

/* Frame boundaries of the live channel passed by `realtime`. */
static double live_boundaries(const player *p, double realtime)
{
    double boundaries = floor(realtime / p->frame_time_s + PLAYER_LIVE_EARLY_FRAMES);
    return isfinite(boundaries) ? boundaries : 0.0;
}

static player_frame live_frame(const player *p, double realtime)
{
    double frame = fmod(live_boundaries(p, realtime), (double)p->frame_count);
    if (frame < 0.0)
        frame += p->frame_count;
    player_frame f = {0};
    f.frame = (int)frame;
    f.position = f.frame;
    f.t = f.frame * p->frame_time_s;
    f.exact = true;
    f.live = true;
    f.grid = f.frame;
    return f;
}

/* Unplaced clip time at `now`. */
static double raw_time(const player *p, double now)
{
    if (p->paused)
        return p->anchor_t;
    return p->anchor_t + (now - p->anchor_mono) * p->speed;
}

/* Hold `raw` (placed) as the clip time of `now`. */
static void anchor_at(player *p, double raw, double now)
{
    p->anchor_t = resolve(p, raw).t;
    p->anchor_mono = now;
}

/* Frame 0 at once, frame k >= 1 at a tick from 3/4 of an interval before
 * its nominal time schedule_start + k / fps to 1/4 after it: the ticks are
 * the multiples of 1 / fps of the monotonic clock, shared by every player
 * at that fps (see player.h). */
static void restart_schedule(player *p, double now)
{
    p->schedule_start = now;
    p->schedule_tick = floor(now * p->fps + PLAYER_TICK_LATE);
    p->k = 0;
}

/* ======================================================================
 * validation
 * ====================================================================== */

static int check_clip(double frame_time_s, int frame_count, bvhd_error *err)
{
    if (frame_count <= 0)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "the clip has no frames");
    if (!(isfinite(frame_time_s) && frame_time_s > 0.0))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "the frame time must be a positive number of seconds");
    return 0;
}

static int check_speed(double speed, bvhd_error *err)
{
    if (!(fabs(speed) <= PLAYER_MAX_SPEED))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "\"speed\" must be a number in [-%g, %g]",
                              PLAYER_MAX_SPEED, PLAYER_MAX_SPEED);
    return 0;
}

static int refuse_live(const player *p, const char *what, bvhd_error *err)
{
    if (p->live)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "%s: '%s' does not apply", LIVE_REFUSAL,
                              what);
    return 0;
}

/* ======================================================================
 * setup
 * ====================================================================== */

player_options player_options_default(void)
{
    player_options o = {.fps = 0.0, .speed = 1.0, .from_t = 0.0, .loop = true, .live = false};
    return o;
}

int player_init(player *p, double frame_time_s, int frame_count, const player_options *o,
                double now, bvhd_error *err)
{
    memset(p, 0, sizeof *p);
    int rc = check_clip(frame_time_s, frame_count, err);
    if (rc)
        return rc;
    if (o->fps != 0.0 && !(o->fps >= PLAYER_MIN_FPS && o->fps <= PLAYER_MAX_FPS))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "\"fps\" must be a number from %g to %g",
                              PLAYER_MIN_FPS, PLAYER_MAX_FPS);
    if ((rc = check_speed(o->speed, err)))
        return rc;
    if (!isfinite(o->from_t))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "\"from\" must be a number of seconds");
    double own_fps = 1.0 / frame_time_s;
    double fps = o->fps != 0.0 ? o->fps : own_fps;
    if (!o->live)
        fps = fps < PLAYER_MIN_FPS ? PLAYER_MIN_FPS : fps > PLAYER_MAX_FPS ? PLAYER_MAX_FPS : fps;
    p->frame_time_s = frame_time_s;
    p->frame_count = frame_count;
    p->live = o->live;
    p->fps = o->live ? own_fps : fps;
    p->speed = o->live ? 1.0 : o->speed;
    p->loop = o->live ? true : o->loop;
    p->grid_s = grid_step(p);
    anchor_at(p, o->live ? 0.0 : o->from_t, now);
    restart_schedule(p, now);
    return 0;
}

int player_rebind(player *p, double frame_time_s, int frame_count, double now, bvhd_error *err)
{
    int rc = check_clip(frame_time_s, frame_count, err);
    if (rc)
        return rc;
    double raw = raw_time(p, now);
    p->frame_time_s = frame_time_s;
    p->frame_count = frame_count;
    if (p->live) {
        p->fps = 1.0 / frame_time_s;
        p->grid_s = grid_step(p);
        return 0;
    }
    anchor_at(p, raw, now);
    return 0;
}

/* ======================================================================
 * the schedule
 * ====================================================================== */

static double due_time(const player *p)
{
    if (p->k == 0)
        return p->schedule_start;
    return (p->schedule_tick + (double)p->k) / p->fps;
}

double player_next_due(const player *p, double now, double realtime)
{
    double delay;
    if (p->live) {
        double next = (live_boundaries(p, realtime) + 1.0) * p->frame_time_s;
        delay = next - realtime;
    } else if (p->paused) {
        delay = PLAYER_MAX_DELAY_S;
    } else {
        delay = due_time(p) - now;
    }
    if (!(delay > 0.0))
        delay = 0.0;
    if (delay > PLAYER_MAX_DELAY_S)
        delay = PLAYER_MAX_DELAY_S;
    return delay;
}

long long player_catch_up(player *p, double now)
{
    if (p->live || p->paused || !(due_time(p) < now - 1.0 / p->fps))
        return 0;
    double behind = floor(now * p->fps) - p->schedule_tick;
    if (!(behind > (double)p->k && behind < 9e18))
        return 0;
    long long skipped = (long long)behind - p->k;
    p->k = (long long)behind;
    return skipped;
}

void player_tick(player *p, double now, double realtime, player_frame *out)
{
    if (p->live) {
        *out = live_frame(p, realtime);
        p->k++;
        return;
    }
    if (p->paused) {
        *out = resolve(p, p->anchor_t);
        return;
    }
    double raw = p->anchor_t + (p->schedule_start + (double)p->k / p->fps - p->anchor_mono) * p->speed;
    *out = resolve(p, raw);
    p->k++;
    if (p->loop)
        return;
    double last = (p->frame_count - 1) * p->frame_time_s;
    double slack = 1e-9 * (last > 1.0 ? last : 1.0);
    if ((p->speed > 0.0 && raw >= last - slack) || (p->speed < 0.0 && raw <= slack)) {
        anchor_at(p, p->speed > 0.0 ? last : 0.0, now);
        p->paused = true;
        p->ended = true;
        *out = resolve(p, p->anchor_t);
        out->ended = true;
    }
}

/* ======================================================================
 * the state
 * ====================================================================== */

void player_state(const player *p, double now, double realtime, player_frame *out)
{
    *out = p->live ? live_frame(p, realtime) : resolve(p, raw_time(p, now));
}

double player_time(const player *p, double now)
{
    if (p->live)
        return 0.0;
    return resolve(p, raw_time(p, now)).t;
}

/* ======================================================================
 * controls
 * ====================================================================== */

int player_pause(player *p, double now, bvhd_error *err)
{
    int rc = refuse_live(p, "pause", err);
    if (rc || p->paused)
        return rc;
    anchor_at(p, raw_time(p, now), now);
    p->paused = true;
    return 0;
}

int player_resume(player *p, double now, bvhd_error *err)
{
    int rc = refuse_live(p, "resume", err);
    if (rc || !p->paused)
        return rc;
    p->anchor_mono = now;
    p->paused = false;
    p->ended = false;
    restart_schedule(p, now);
    return 0;
}

int player_seek_time(player *p, double t, double now, bvhd_error *err)
{
    int rc = refuse_live(p, "seek", err);
    if (rc)
        return rc;
    double position;
    if (sample_locate(p->frame_time_s, p->frame_count, t, p->loop, &position, NULL))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "seek needs \"t\": a finite number of seconds");
    anchor_at(p, t, now);
    p->ended = false;
    restart_schedule(p, now);
    return 0;
}

int player_seek_frame(player *p, long long frame, double now, bvhd_error *err)
{
    return player_seek_time(p, (double)frame * p->frame_time_s, now, err);
}

int player_set_speed(player *p, double speed, double now, bvhd_error *err)
{
    int rc = refuse_live(p, "speed", err);
    if (rc || (rc = check_speed(speed, err)))
        return rc;
    double raw = raw_time(p, now);
    p->speed = speed;
    p->grid_s = grid_step(p);
    anchor_at(p, raw, now); /* on the new grid */
    restart_schedule(p, now);
    return 0;
}
