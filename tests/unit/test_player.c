/* test_player.c - the playback clock (src/core/player.{h,c}).
 *
 * No clock is read: every test drives a fake monotonic `now` (and a fake
 * `realtime` for live players). The clip is walk.bvh's shape: 120 frames
 * at 30 fps (frame time 1/30 s), duration 4 s, last frame at 119/30 s.
 * Expected values are computed here from the definitions in docs/STREAM.md
 * (frame k due at start + k / fps, showing t0 + k / fps · speed).
 */
#include "support.h"

#include <string.h>

#include "core/player.h"

static const double FT = 1.0 / 30.0;
static const int FRAMES = 120;
static const double LAST = 119.0 / 30.0;

static player make(double fps, double speed, double from_t, bool loop, double now)
{
    player_options o = player_options_default();
    o.fps = fps;
    o.speed = speed;
    o.from_t = from_t;
    o.loop = loop;
    player p;
    bvhd_error err = {0};
    int rc = player_init(&p, FT, FRAMES, &o, now, &err);
    if (rc)
        fail_msg("player_init: %d %s", rc, err.message);
    return p;
}

static player_frame tick(player *p, double now)
{
    player_frame f;
    player_tick(p, now, 0.0, &f);
    return f;
}

static void assert_frame(const player_frame *f, int frame, bool exact)
{
    if (f->frame != frame || f->exact != exact)
        fail_msg("frame %d (exact %d, t %.17g, position %.17g), expected frame %d (exact %d)",
                 f->frame, (int)f->exact, f->t, f->position, frame, (int)exact);
    if (exact)
        assert_near(f->t, frame * FT, 0.0);
}

/* ---- setup ---------------------------------------------------------------------- */

static void test_init_refusals(void **state)
{
    (void)state;
    player p;
    player_options o = player_options_default();
    bvhd_error err = {0};
    assert_int_equal(player_init(&p, FT, 0, &o, 0.0, &err), BVHD_E_ARGUMENT);
    assert_int_equal(err.code, BVHD_E_ARGUMENT);
    assert_string_equal(err.message, "the clip has no frames");
    const double bad_frame_times[] = {0.0, -FT, NAN, INFINITY};
    for (size_t i = 0; i < 4; i++)
        assert_int_equal(player_init(&p, bad_frame_times[i], FRAMES, &o, 0.0, NULL), BVHD_E_ARGUMENT);
    const double bad_fps[] = {0.05, 240.5, -30, NAN, INFINITY};
    for (size_t i = 0; i < 5; i++) {
        o = player_options_default();
        o.fps = bad_fps[i];
        bvhd_error e = {0};
        assert_int_equal(player_init(&p, FT, FRAMES, &o, 0.0, &e), BVHD_E_ARGUMENT);
        assert_non_null(strstr(e.message, "\"fps\""));
    }
    const double bad_speed[] = {16.5, -17, NAN, -INFINITY};
    for (size_t i = 0; i < 4; i++) {
        o = player_options_default();
        o.speed = bad_speed[i];
        bvhd_error e = {0};
        assert_int_equal(player_init(&p, FT, FRAMES, &o, 0.0, &e), BVHD_E_ARGUMENT);
        assert_non_null(strstr(e.message, "\"speed\""));
    }
    o = player_options_default();
    o.from_t = NAN;
    assert_int_equal(player_init(&p, FT, FRAMES, &o, 0.0, NULL), BVHD_E_ARGUMENT);
    /* the ends of the ranges are accepted */
    const double good[][2] = {{0.1, 16}, {240, -16}, {60, 0}};
    for (size_t i = 0; i < 3; i++) {
        o = player_options_default();
        o.fps = good[i][0];
        o.speed = good[i][1];
        assert_int_equal(player_init(&p, FT, FRAMES, &o, 0.0, NULL), 0);
        assert_near(p.fps, good[i][0], 0.0);
        assert_near(p.speed, good[i][1], 0.0);
    }
}

static void test_defaults(void **state)
{
    (void)state;
    player_options o = player_options_default();
    assert_near(o.speed, 1.0, 0.0);
    assert_true(o.loop);
    assert_false(o.live);
    player p;
    assert_int_equal(player_init(&p, FT, FRAMES, &o, 5.0, NULL), 0);
    assert_near(p.fps, 30.0, 1e-12); /* the clip's own */
    assert_false(p.paused);
    assert_near(player_next_due(&p, 5.0, 0.0), 0.0, 0.0); /* frame 0 at once */
    /* a clip faster or slower than the fps range: its own fps brought into it */
    assert_int_equal(player_init(&p, 0.001, FRAMES, &o, 0.0, NULL), 0);
    assert_near(p.fps, PLAYER_MAX_FPS, 0.0);
    assert_int_equal(player_init(&p, 20.0, FRAMES, &o, 0.0, NULL), 0);
    assert_near(p.fps, PLAYER_MIN_FPS, 0.0);
    /* `from` is placed: wrapped when looping, clamped when not */
    p = make(0, 1, 9.5, true, 0.0);
    assert_near(player_time(&p, 0.0), 1.5, 1e-12);
    p = make(0, 1, 9.5, false, 0.0);
    assert_near(player_time(&p, 0.0), LAST, 0.0);
    p = make(0, 1, -2, false, 0.0);
    assert_near(player_time(&p, 0.0), 0.0, 0.0);
}

/* ---- the schedule ------------------------------------------------------------------ */

/* 600 frames at 60 fps, every timer firing late by up to 80 % of a frame:
 * the due times stay exactly start + k / 60 (a schedule that re-armed one
 * interval after each late firing would be seconds behind by the end), and
 * each frame shows the clip time of its due time, not of its lateness. */
static void test_schedule_without_drift(void **state)
{
    (void)state;
    const double start = 1000.0;
    player p = make(60, 1, 0, true, start);
    uint64_t random = 0x9e3779b97f4a7c15u;
    double now = start, previous_due = start - 1.0 / 60.0;
    for (int k = 0; k < 600; k++) {
        double due = now + player_next_due(&p, now, 0.0);
        assert_near(due, start + k / 60.0, 1e-9);
        assert_near(due - previous_due, 1.0 / 60.0, 1e-9);
        previous_due = due;
        now = due + support_random_range(&random, 0.0, 0.8 / 60.0); /* the timer fires late */
        player_frame f = tick(&p, now);
        assert_near(f.t, fmod(k / 60.0, 4.0), 1e-9);
        if (k % 2 == 0)
            assert_frame(&f, (k / 2) % FRAMES, true);
        else
            assert_true(!f.exact && f.frame == (k / 2) % FRAMES);
        assert_int_equal(player_catch_up(&p, now), 0); /* never a frame behind */
    }
    assert_int_equal(p.k, 600);
    assert_near(now + player_next_due(&p, now, 0.0), start + 10.0, 1e-9);
}

/* Players started at different moments (and restarted by a seek) are due
 * at the same instants after their frame 0: the multiples of 1 / fps of
 * the monotonic clock, so a server serves every stream at one fps in one
 * batch per tick. Each still shows the clip time of its own start + k / fps,
 * and is due from 3/4 of an interval before that moment to 1/4 after it;
 * frame 1 comes at least 1/4 of an interval after frame 0 (sent at once). */
static void test_schedule_shares_ticks(void **state)
{
    (void)state;
    const double starts[] = {1000.0031, 1000.0109, 1000.0160, 1000.00001, 1000.0083};
    enum { PLAYERS = sizeof starts / sizeof *starts };
    double at_tick[200] = {0}; /* the due time every player gave for tick j after 1000 */
    for (int i = 0; i < PLAYERS; i++) {
        player p = make(60, 1, 0, true, starts[i]);
        assert_near(player_next_due(&p, starts[i], 0.0), 0.0, 0.0); /* frame 0 at once */
        assert_near(tick(&p, starts[i]).t, 0.0, 0.0);
        double now = starts[i], previous = starts[i];
        for (int k = 1; k < 120; k++) {
            double due = now + player_next_due(&p, now, 0.0);
            double nominal = starts[i] + k / 60.0;
            assert_true(due >= nominal - (1.0 - PLAYER_TICK_LATE) / 60.0 - 1e-9);
            assert_true(due <= nominal + PLAYER_TICK_LATE / 60.0 + 1e-9);
            assert_true(due - previous >= (k == 1 ? PLAYER_TICK_LATE : 1.0) / 60.0 - 1e-9);
            double j = (due - 1000.0) * 60.0;
            assert_near(j, round(j), 1e-6); /* on a tick */
            int slot = (int)round(j);
            assert_true(slot > 0 && slot < 200);
            if (at_tick[slot] != 0.0)
                assert_true(due == at_tick[slot]); /* the very same instant for every player */
            at_tick[slot] = due;
            now = due + 0.001; /* the timer fires a little late */
            player_frame f = tick(&p, now);
            assert_near(f.t, fmod(k / 60.0, 4.0), 1e-9); /* the clip time of its own start */
            assert_int_equal(player_catch_up(&p, now), 0);
            previous = due;
        }
        if (i == 1) { /* a seek restarts the count on the same ticks */
            bvhd_error err = {0};
            const double at = 1002.5037; /* 1000 + 150.222 / 60 */
            assert_int_equal(player_seek_time(&p, 1.0, at, &err), 0);
            assert_near(player_next_due(&p, at, 0.0), 0.0, 0.0);
            assert_near(tick(&p, at).t, 1.0, 1e-12);
            assert_near(at + player_next_due(&p, at, 0.0), 1000.0 + 151.0 / 60.0, 1e-9);
        }
    }
}

static void test_skip_ahead(void **state)
{
    (void)state;
    const double start = 50.0;
    player p = make(30, 1, 0, true, start);
    assert_frame((player_frame[]){tick(&p, start)}, 0, true);
    /* the next look comes 1.01 s later: 30 frames were due since, the one
     * due at 50 + 30/30 is the frame due now; 1 … 29 are skipped */
    double now = start + 1.01;
    assert_near(player_next_due(&p, now, 0.0), 0.0, 0.0); /* no burst: one frame, now */
    assert_int_equal(player_catch_up(&p, now), 29);
    assert_int_equal(p.k, 30);
    assert_near(player_next_due(&p, now, 0.0), 0.0, 0.0);
    player_frame f = tick(&p, now);
    assert_frame(&f, 30, true);
    assert_near(f.t, 1.0, 1e-12);
    assert_int_equal(player_catch_up(&p, now), 0);
    assert_near(player_next_due(&p, now, 0.0), start + 31.0 / 30.0 - now, 1e-9);

    /* less than a frame interval behind: no skip, the late frame is sent */
    p = make(30, 1, 0, true, start);
    tick(&p, start);
    now = start + 1.0 / 30.0 + 0.9 / 30.0;
    assert_int_equal(player_catch_up(&p, now), 0);
    assert_frame((player_frame[]){tick(&p, now)}, 1, true);

    /* paused: nothing is due, nothing skipped */
    assert_int_equal(player_pause(&p, now, NULL), 0);
    assert_int_equal(player_catch_up(&p, now + 100.0), 0);
    assert_near(player_next_due(&p, now + 100.0, 0.0), PLAYER_MAX_DELAY_S, 0.0);
}

static void test_pause_resume_keeps_clip_time(void **state)
{
    (void)state;
    player p = make(30, 1, 0, true, 10.0);
    tick(&p, 10.0);
    assert_int_equal(player_pause(&p, 11.3, NULL), 0);
    assert_true(p.paused);
    assert_near(player_time(&p, 11.3), 1.3, 1e-12);
    /* time passes: the clip time does not */
    assert_near(player_time(&p, 20.0), 1.3, 1e-12);
    player_frame f;
    player_state(&p, 20.0, 0.0, &f);
    assert_frame(&f, 39, true);
    long long k = p.k;
    f = tick(&p, 20.0); /* a tick while paused shows the held frame */
    assert_frame(&f, 39, true);
    assert_false(f.ended);
    assert_int_equal(p.k, k);
    /* pausing again changes nothing */
    assert_int_equal(player_pause(&p, 25.0, NULL), 0);
    assert_near(player_time(&p, 25.0), 1.3, 1e-12);

    assert_int_equal(player_resume(&p, 30.0, NULL), 0);
    assert_false(p.paused);
    assert_near(player_time(&p, 30.0), 1.3, 1e-12);
    assert_near(player_next_due(&p, 30.0, 0.0), 0.0, 0.0);
    assert_frame((player_frame[]){tick(&p, 30.0)}, 39, true);
    assert_near(player_next_due(&p, 30.0, 0.0), 1.0 / 30.0, 1e-12);
    assert_frame((player_frame[]){tick(&p, 30.0 + 1.0 / 30.0)}, 40, true);
    assert_near(player_time(&p, 30.5), 1.8, 1e-12);
    /* resuming a playing player changes nothing */
    assert_int_equal(player_resume(&p, 30.5, NULL), 0);
    assert_int_equal(p.k, 2);
    assert_near(player_time(&p, 30.5), 1.8, 1e-12);
}

static void test_negative_speed(void **state)
{
    (void)state;
    /* looping backwards through 0: 3 2 1 0 119 118 */
    player p = make(30, -1, 0.1, true, 0.0);
    const int expected[] = {3, 2, 1, 0, 119, 118, 117};
    for (int k = 0; k < 7; k++) {
        player_frame f = tick(&p, k / 30.0);
        assert_frame(&f, expected[k], true);
        assert_false(f.ended);
    }
    assert_false(p.paused);
    /* speed -2 at 60 fps: one frame back per tick, from frame 60 */
    p = make(60, -2, 2.0, true, 0.0);
    for (int k = 0; k < 5; k++)
        assert_frame((player_frame[]){tick(&p, k / 60.0)}, 60 - k, true);
    assert_near(player_time(&p, 1.0), 0.0, 1e-12);
    assert_near(player_time(&p, 1.5), 3.0, 1e-12); /* wrapped: -1 s is 3 s */
}

static void test_speed_zero_holds(void **state)
{
    (void)state;
    player p = make(30, 1, 0, true, 0.0);
    assert_int_equal(player_seek_time(&p, 1.5, 0.0, NULL), 0);
    assert_int_equal(player_set_speed(&p, 0.0, 0.2, NULL), 0);
    assert_near(player_time(&p, 0.2), 1.7, 1e-12);
    double now = 0.2;
    for (int k = 0; k < 100; k++) {
        now += player_next_due(&p, now, 0.0);
        player_frame f = tick(&p, now);
        assert_frame(&f, 51, true);
        assert_false(f.ended);
        assert_near(player_next_due(&p, now, 0.0), 1.0 / 30.0, 1e-9); /* frames keep coming */
    }
    assert_near(player_time(&p, 1000.0), 1.7, 1e-12);
    /* not looping, held on the last frame: no end */
    p = make(30, 0, LAST, false, 0.0);
    for (int k = 0; k < 10; k++) {
        player_frame f = tick(&p, k / 30.0);
        assert_frame(&f, 119, true);
        assert_false(f.ended);
    }
    assert_false(p.paused || p.ended);
}

static void test_loop_wrap_at_duration(void **state)
{
    (void)state;
    player p = make(30, 1, 3.9, true, 0.0);
    const int expected[] = {117, 118, 119, 0, 1, 2};
    for (int k = 0; k < 6; k++) {
        player_frame f = tick(&p, k / 30.0);
        assert_frame(&f, expected[k], true);
        assert_true(f.t >= 0.0 && f.t < 4.0);
    }
    /* a tick a hair below the duration (speed 1 - 1e-10: frame 120 of the
     * schedule shows t = 4 - 4e-10) is frame 0 at t 0, exact */
    p = make(30, 1.0 - 1e-10, 0.0, true, 0.0);
    for (int k = 0; k <= 120; k++) {
        player_frame g = tick(&p, k / 30.0);
        assert_true(g.t >= 0.0 && g.t < 4.0);
        assert_frame(&g, k % FRAMES, true);
    }
    /* so is a seek there */
    assert_int_equal(player_seek_time(&p, 4.0 - 1e-9, 1.0, NULL), 0);
    assert_near(player_time(&p, 1.0), 0.0, 0.0);
    assert_frame((player_frame[]){tick(&p, 1.0)}, 0, true);
    /* half-way between the last frame and the duration: at 30 fps the grid
     * point nearest is 120/30, the duration, so frame 0 */
    assert_int_equal(player_seek_time(&p, 4.0 - 0.5 / 30.0, 2.0, NULL), 0);
    player_frame f = tick(&p, 2.0);
    assert_frame(&f, 0, true);
    assert_true(f.grid == 0);
    /* at 60 fps it is grid point 239, which blends into frame 0 */
    p = make(60, 1.0, 0.0, true, 0.0);
    assert_int_equal(player_seek_time(&p, 4.0 - 0.5 / 30.0, 2.0, NULL), 0);
    f = tick(&p, 2.0);
    assert_true(f.frame == 119 && !f.exact && f.grid == 239);
    assert_near(f.position, 119.5, 1e-9);
    /* the doc's tiny clip: 2 frames of 0.5 s at 30 fps, speed 15: every
     * frame on a clip frame, alternating, t in [0, 1) */
    player_options o = player_options_default();
    o.fps = 30;
    o.speed = 15;
    assert_int_equal(player_init(&p, 0.5, 2, &o, 0.0, NULL), 0);
    for (int k = 0; k < 60; k++) {
        player_frame g = tick(&p, k / 30.0);
        assert_true(g.exact && g.frame == k % 2);
        assert_near(g.t, 0.5 * (k % 2), 0.0);
    }
}

/* ---- the frame grid ------------------------------------------------------------------- */

/* Two players of the same grid (fps, |speed|, loop) started at different
 * moments and clip times show the same t for the same grid point; seeks
 * snap to the nearest grid point; a speed change moves to the new grid. */
static void test_frame_grid(void **state)
{
    (void)state;
    player a = make(60, 1, 0.0, true, 0.0);
    player b = make(60, 1, 1.0 + 0.3 / 60.0, true, 0.123); /* snaps to 60/60 */
    assert_near(a.grid_s, 1.0 / 60.0, 0.0);
    assert_near(player_time(&b, 0.123), 1.0, 0.0);
    for (int k = 0; k < 300; k++) {
        player_frame fa = tick(&a, k / 60.0), fb = tick(&b, 0.123 + k / 60.0);
        assert_true(fa.grid == k % 240 && fb.grid == (k + 60) % 240);
        if (k >= 60) { /* a is where b was 60 ticks earlier: re-run b's grid point */
            player c = make(60, 1, fa.t, true, 5.0);
            player_frame fc = tick(&c, 5.0);
            assert_true(fc.grid == fa.grid && fc.t == fa.t && fc.frame == fa.frame);
        }
        assert_near(fa.t, (k % 240) / 60.0, 1e-12);
    }
    /* seek: nearest grid point, ties up */
    assert_int_equal(player_seek_time(&a, 0.51 / 60.0, 10.0, NULL), 0);
    assert_near(player_time(&a, 10.0), 1.0 / 60.0, 0.0);
    assert_int_equal(player_seek_time(&a, 2.49 / 60.0, 10.0, NULL), 0);
    assert_near(player_time(&a, 10.0), 2.0 / 60.0, 1e-15);
    /* speed 2 at 60 fps: the grid of 30 fps at speed 1 (2/60 = 1/30) */
    assert_int_equal(player_set_speed(&a, 2.0, 10.0, NULL), 0);
    assert_near(a.grid_s, 1.0 / 30.0, 1e-18);
    player_frame f = tick(&a, 10.0);
    assert_true(f.grid == 1 && f.exact && f.frame == 1); /* 2/60 is grid point 1 of 1/30 */
    f = tick(&a, 10.0 + 1.0 / 60.0);
    assert_true(f.grid == 2 && f.exact && f.frame == 2);
    /* speed 0 holds a grid point of 1 / fps; negative speeds share |speed|'s grid */
    assert_int_equal(player_set_speed(&a, -2.0, 11.0, NULL), 0);
    assert_near(a.grid_s, 1.0 / 30.0, 1e-18);
    assert_int_equal(player_set_speed(&a, 0.0, 12.0, NULL), 0);
    assert_near(a.grid_s, 1.0 / 60.0, 0.0);
    /* live: the grid is the clip's frames */
    player_options o = player_options_default();
    o.live = true;
    player live;
    assert_int_equal(player_init(&live, FT, FRAMES, &o, 0.0, NULL), 0);
    player_frame l = {0};
    player_tick(&live, 0.0, 1000.5, &l);
    assert_true(l.grid == l.frame && l.live);
}

/* ---- the end of a clip that does not loop ---------------------------------------------- */

static void test_end_forward(void **state)
{
    (void)state;
    player p = make(30, 1, 3.9, false, 0.0);
    const int expected[] = {117, 118, 119};
    player_frame f;
    for (int k = 0; k < 3; k++) {
        f = tick(&p, k / 30.0);
        assert_frame(&f, expected[k], true);
        assert_int_equal(f.ended, k == 2);
    }
    assert_true(p.paused && p.ended);
    /* "end" carries the time of the state: the last frame */
    assert_near(player_time(&p, 0.1), LAST, 0.0);
    assert_near(f.t, LAST, 0.0);
    assert_near(player_next_due(&p, 0.1, 0.0), PLAYER_MAX_DELAY_S, 0.0);
    f = tick(&p, 0.2); /* nothing more ends */
    assert_frame(&f, 119, true);
    assert_false(f.ended);

    /* resume at the end: the next tick ends again, on the last frame */
    assert_int_equal(player_resume(&p, 1.0, NULL), 0);
    assert_false(p.ended || p.paused);
    f = tick(&p, 1.0);
    assert_true(f.ended);
    assert_frame(&f, 119, true);

    /* seek clears the end and keeps the pause; resume plays on from there */
    assert_int_equal(player_seek_frame(&p, 100, 2.0, NULL), 0);
    assert_true(p.paused && !p.ended);
    assert_near(player_time(&p, 2.0), 100 * FT, 0.0);
    assert_int_equal(player_resume(&p, 3.0, NULL), 0);
    assert_frame((player_frame[]){tick(&p, 3.0)}, 100, true);

    /* a schedule that overshoots the last frame ends on the last frame
     * exactly: at 7 fps `from` 3.8 snaps to the grid point 27/7 = 3.857,
     * and the next, 28/7 = 4, is past the last frame */
    p = make(7, 1, 3.8, false, 0.0);
    f = tick(&p, 0.0);
    assert_false(f.ended);
    assert_true(f.frame == 115 && !f.exact && f.grid == 27);
    assert_near(f.t, 27.0 / 7.0, 1e-12);
    f = tick(&p, 1.0 / 7.0);
    assert_true(f.ended);
    assert_frame(&f, 119, true);
    assert_near(player_time(&p, 5.0), LAST, 0.0);

    /* a long clip (5 min at 120 fps): the end slack, 1e-9 × last, is wider
     * than the snap to a frame; the end frame is still the last frame, exact,
     * at the "end" time */
    player_options o = player_options_default();
    o.loop = false;
    o.fps = 120;
    double last = 35999.0 / 120.0;
    o.from_t = last - 2e-7;
    assert_int_equal(player_init(&p, 1.0 / 120.0, 36000, &o, 0.0, NULL), 0);
    player_tick(&p, 0.0, 0.0, &f);
    assert_true(f.ended && f.exact);
    assert_int_equal(f.frame, 35999);
    assert_near(f.t, last, 0.0);
    assert_near(player_time(&p, 1.0), f.t, 0.0);
}

static void test_end_backward(void **state)
{
    (void)state;
    player p = make(30, -1, 0.1, false, 0.0);
    const int expected[] = {3, 2, 1, 0};
    player_frame f;
    for (int k = 0; k < 4; k++) {
        f = tick(&p, k / 30.0);
        assert_frame(&f, expected[k], true);
        assert_int_equal(f.ended, k == 3);
    }
    assert_near(f.t, 0.0, 0.0);
    assert_true(p.paused && p.ended);
    assert_near(player_time(&p, 9.0), 0.0, 0.0);
    /* overshooting below 0 at speed -16 also ends on frame 0 */
    p = make(30, -16, 1.0, false, 0.0);
    for (int k = 0; !p.ended && k < 10; k++)
        f = tick(&p, k / 30.0);
    assert_true(f.ended);
    assert_frame(&f, 0, true);
}

/* ---- seek: the state, not the request --------------------------------------------------- */

/* After a seek, player_time (what the ack reports) is the t of the frame the
 * next tick shows, paused or not. */
static void check_seek(bool loop, bool paused, bool by_frame, double request, int frame,
                       double t)
{
    player p = make(30, 1, 1.0, loop, 0.0);
    tick(&p, 0.0);
    if (paused)
        assert_int_equal(player_pause(&p, 0.5, NULL), 0);
    bvhd_error err = {0};
    int rc = by_frame ? player_seek_frame(&p, (long long)request, 0.7, &err)
                      : player_seek_time(&p, request, 0.7, &err);
    assert_int_equal(rc, 0);
    assert_int_equal(p.paused, paused);
    double reported = player_time(&p, 0.7);
    assert_near(reported, t, 1e-12);
    player_frame shown;
    player_state(&p, 0.7, 0.0, &shown);
    assert_near(shown.t, reported, 0.0);
    if (!paused)
        assert_near(player_next_due(&p, 0.7, 0.0), 0.0, 0.0);
    shown = tick(&p, 0.7);
    assert_frame(&shown, frame, true);
    assert_near(shown.t, reported, 0.0);
}

static void test_seek_reports_the_state(void **state)
{
    (void)state;
    for (int paused = 0; paused < 2; paused++) {
        /* seek {"frame":200} on the 120-frame clip */
        check_seek(false, paused, true, 200, 119, 119.0 / 30.0); /* 3.966667 */
        check_seek(true, paused, true, 200, 80, 80.0 / 30.0);    /* 2.666667 */
        /* seek {"t":-5} */
        check_seek(false, paused, false, -5.0, 0, 0.0);
        check_seek(true, paused, false, -5.0, 90, 3.0);
        /* seek {"t":5} on the 4 s loop, and a seek inside the clip */
        check_seek(true, paused, false, 5.0, 30, 1.0);
        check_seek(false, paused, false, 1.5, 45, 1.5);
        check_seek(true, paused, true, -1, 119, LAST);
        check_seek(true, paused, true, 120, 0, 0.0);
    }
    player p = make(30, 1, 0, true, 0.0);
    bvhd_error err = {0};
    assert_int_equal(player_seek_time(&p, NAN, 1.0, &err), BVHD_E_ARGUMENT);
    assert_non_null(strstr(err.message, "seek"));
    assert_near(player_time(&p, 1.0), 1.0, 1e-12); /* unchanged */
}

static void test_speed_change_keeps_clip_time(void **state)
{
    (void)state;
    player p = make(30, 1, 0, true, 0.0);
    tick(&p, 0.0);
    assert_int_equal(player_set_speed(&p, 2.0, 1.0, NULL), 0);
    assert_near(player_time(&p, 1.0), 1.0, 1e-12);
    assert_near(player_next_due(&p, 1.0, 0.0), 0.0, 0.0); /* restarted */
    for (int k = 0; k < 5; k++)
        assert_frame((player_frame[]){tick(&p, 1.0 + k / 30.0)}, 30 + 2 * k, true);
    bvhd_error err = {0};
    assert_int_equal(player_set_speed(&p, 16.01, 2.0, &err), BVHD_E_ARGUMENT);
    assert_non_null(strstr(err.message, "\"speed\""));
    assert_int_equal(player_set_speed(&p, NAN, 2.0, NULL), BVHD_E_ARGUMENT);
    assert_near(p.speed, 2.0, 0.0);
    /* while paused: the held time stays, and stays paused */
    assert_int_equal(player_pause(&p, 2.0, NULL), 0);
    assert_int_equal(player_set_speed(&p, -1.0, 3.0, NULL), 0);
    assert_true(p.paused);
    assert_near(player_time(&p, 9.0), 3.0, 1e-12);
}

/* ---- live ------------------------------------------------------------------------------ */

static void test_live_frames(void **state)
{
    (void)state;
    player_options o = player_options_default();
    o.live = true;
    o.speed = 3;  /* ignored */
    o.from_t = 2; /* ignored */
    o.loop = false;
    o.fps = 12;
    player a, b;
    assert_int_equal(player_init(&a, FT, FRAMES, &o, 5.0, NULL), 0);
    assert_int_equal(player_init(&b, FT, FRAMES, &o, 777.0, NULL), 0);
    assert_true(a.live && a.loop);
    assert_near(a.speed, 1.0, 0.0);
    assert_near(a.fps, 30.0, 1e-12);
    /* 1e9 s is 3e10 frames, a multiple of 120: 0.5 s later is frame 15 */
    const double epoch = 1e9, late = 1e-4;
    player_frame f, g;
    player_tick(&a, 5.0, epoch + 0.5 + late, &f);
    player_tick(&b, 3.0, epoch + 0.5 + late, &g); /* any monotonic time: the same frame */
    assert_true(f.live && f.exact && !f.ended);
    assert_int_equal(f.frame, 15);
    assert_near(f.t, 15 * FT, 0.0);
    assert_int_equal(g.frame, 15);
    assert_near(player_next_due(&a, 5.0, epoch + 0.5 + late), FT - late, 1e-6);
    /* each frame boundary shows the next frame, wrapping every 4 s */
    for (int n = 0; n < 300; n++) {
        player_tick(&a, 0.0, epoch + n * FT + late, &f);
        assert_int_equal(f.frame, n % FRAMES);
    }
    /* a timer firing a few microseconds before the boundary (the real-time
     * clock slewed) shows the new frame, and the next is a frame away */
    double early = epoch + 16 * FT - 5e-6;
    player_tick(&a, 0.0, early, &f);
    assert_int_equal(f.frame, 16);
    assert_near(player_next_due(&a, 0.0, early), FT, 1e-5);
    /* the state is the same frame, without a tick */
    player_state(&a, 0.0, epoch + 0.5 + late, &f);
    assert_true(f.live && f.frame == 15);
    /* controls do not apply */
    bvhd_error err = {0};
    assert_int_equal(player_pause(&a, 1.0, &err), BVHD_E_ARGUMENT);
    assert_string_equal(err.message, "a live subscription follows the shared clock: 'pause' does not apply");
    assert_int_equal(player_resume(&a, 1.0, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(player_seek_time(&a, 1.0, 1.0, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(player_seek_frame(&a, 1, 1.0, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(player_set_speed(&a, 2.0, 1.0, NULL), BVHD_E_ARGUMENT);
    assert_false(a.paused);
    assert_int_equal(player_catch_up(&a, 1e6), 0);
}

/* ---- a re-upload under the subscription ------------------------------------------------ */

static void test_rebind_to_a_shorter_clip(void **state)
{
    (void)state;
    /* looping at t 3.5 on the 4 s clip; the new clip is 60 frames, 2 s */
    player p = make(30, 1, 3.5, true, 0.0);
    tick(&p, 0.0);
    double due = player_next_due(&p, 0.0, 0.0);
    assert_int_equal(player_rebind(&p, FT, 60, 0.0, NULL), 0);
    assert_near(player_time(&p, 0.0), 1.5, 1e-12);
    assert_int_equal(p.k, 1);
    assert_near(player_next_due(&p, 0.0, 0.0), due, 0.0); /* the schedule goes on */
    assert_frame((player_frame[]){tick(&p, due)}, 46, true);

    /* not looping: clamped to the new last frame, which the next tick ends on */
    p = make(30, 1, 3.5, false, 0.0);
    tick(&p, 0.0);
    assert_int_equal(player_rebind(&p, FT, 60, 0.0, NULL), 0);
    assert_near(player_time(&p, 0.0), 59 * FT, 0.0);
    player_frame f = tick(&p, 1.0 / 30.0);
    assert_true(f.ended);
    assert_frame(&f, 59, true);

    /* paused: the held time is placed in the new clip */
    p = make(30, 1, 3.5, true, 0.0);
    assert_int_equal(player_pause(&p, 0.0, NULL), 0);
    assert_int_equal(player_rebind(&p, FT, 60, 5.0, NULL), 0);
    assert_true(p.paused);
    assert_near(player_time(&p, 9.0), 1.5, 1e-12);

    /* another frame time, same duration: the clip time stays, frames change */
    p = make(30, 1, 3.5, true, 0.0);
    assert_int_equal(player_rebind(&p, 1.0 / 60.0, 240, 0.0, NULL), 0);
    player_state(&p, 0.0, 0.0, &f);
    assert_true(f.exact && f.frame == 210);
    assert_near(f.t, 3.5, 1e-12);

    /* a clip without frames is refused and changes nothing */
    player before = p;
    bvhd_error err = {0};
    assert_int_equal(player_rebind(&p, FT, 0, 1.0, &err), BVHD_E_ARGUMENT);
    assert_string_equal(err.message, "the clip has no frames");
    assert_memory_equal(&p, &before, sizeof p);

    /* live: the new clip's frames and fps */
    player_options o = player_options_default();
    o.live = true;
    assert_int_equal(player_init(&p, FT, FRAMES, &o, 0.0, NULL), 0);
    assert_int_equal(player_rebind(&p, 1.0 / 60.0, 100, 0.0, NULL), 0);
    assert_near(p.fps, 60.0, 1e-12);
    player_tick(&p, 0.0, 1e9 + 2.0 + 1e-4, &f); /* 6e10 + 120 frames: 20 of 100 */
    assert_int_equal(f.frame, 20);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_init_refusals),
        cmocka_unit_test(test_defaults),
        cmocka_unit_test(test_schedule_without_drift),
        cmocka_unit_test(test_schedule_shares_ticks),
        cmocka_unit_test(test_skip_ahead),
        cmocka_unit_test(test_pause_resume_keeps_clip_time),
        cmocka_unit_test(test_negative_speed),
        cmocka_unit_test(test_speed_zero_holds),
        cmocka_unit_test(test_loop_wrap_at_duration),
        cmocka_unit_test(test_end_forward),
        cmocka_unit_test(test_end_backward),
        cmocka_unit_test(test_seek_reports_the_state),
        cmocka_unit_test(test_frame_grid),
        cmocka_unit_test(test_speed_change_keeps_clip_time),
        cmocka_unit_test(test_live_frames),
        cmocka_unit_test(test_rebind_to_a_shorter_clip),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
