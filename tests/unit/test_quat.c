/* test_quat.c - vectors, quaternions and Euler angles (src/core/quat.{h,c}).
 *
 * Expected values are worked out by hand from the definitions, using the
 * right-hand rule for a quarter turn:
 *     Rx(90): y -> z, z -> -y      Ry(90): z -> x, x -> -z
 *     Rz(90): x -> y, y -> -x
 * and "order ZXY" meaning R = Rz·Rx·Ry, so a vector is turned by Ry first,
 * then Rx, then Rz.
 */
#include "support.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/quat.h"

static const double TIGHT = 1e-12;

static void euler_quat(double q[4], const char *order_text, double a0, double a1, double a2)
{
    euler_order order;
    assert_int_equal(euler_order_parse(&order, order_text), 0);
    double angles[3] = {a0, a1, a2};
    quat_from_euler_deg(q, &order, angles);
}

static void axis_quat(double q[4], double x, double y, double z, double angle_deg)
{
    double axis[3] = {x, y, z};
    quat_from_axis_angle(q, axis, angle_deg * BVHD_DEG_TO_RAD);
}

static void rotate(double out[3], const double q[4], double x, double y, double z)
{
    double v[3] = {x, y, z};
    quat_rotate(out, q, v);
}

/* Largest displacement of the three unit axes between two rotations: 0
 * for the same rotation whatever the quaternions' signs. */
static double rotation_distance(const double a[4], const double b[4])
{
    double worst = 0.0;
    for (int axis = 0; axis < 3; axis++) {
        double e[3] = {0.0, 0.0, 0.0};
        e[axis] = 1.0;
        double ra[3], rb[3];
        quat_rotate(ra, a, e);
        quat_rotate(rb, b, e);
        double d = vec3_distance(ra, rb);
        if (!(d <= worst)) /* NaN counts as the worst */
            worst = isnan(d) ? INFINITY : d;
    }
    return worst;
}

static double quat_norm(const double q[4])
{
    return sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
}

static int all_finite(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

/* ---- axis-angle, rotate, multiply, matrix --------------------------------- */

static void test_quarter_turns_by_hand(void **state)
{
    (void)state;
    double q[4], v[3];
    axis_quat(q, 1, 0, 0, 90);
    rotate(v, q, 0, 1, 0);
    assert_vec3_near(v, 0, 0, 1, TIGHT);
    rotate(v, q, 0, 0, 1);
    assert_vec3_near(v, 0, -1, 0, TIGHT);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 1, 0, 0, TIGHT);

    axis_quat(q, 0, 1, 0, 90);
    rotate(v, q, 0, 0, 1);
    assert_vec3_near(v, 1, 0, 0, TIGHT);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 0, 0, -1, TIGHT);

    axis_quat(q, 0, 0, 1, 90);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 0, 1, 0, TIGHT);
    rotate(v, q, 0, 1, 0);
    assert_vec3_near(v, -1, 0, 0, TIGHT);

    /* 30 degrees about Y: x -> (cos 30, 0, -sin 30) = (sqrt(3)/2, 0, -1/2) */
    axis_quat(q, 0, 1, 0, 30);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, sqrt(3.0) / 2.0, 0, -0.5, TIGHT);

    /* 120 degrees about (1,1,1)/sqrt(3) cycles the axes x -> y -> z -> x */
    double s = 1.0 / sqrt(3.0);
    axis_quat(q, s, s, s, 120);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 0, 1, 0, TIGHT);
    rotate(v, q, 0, 1, 0);
    assert_vec3_near(v, 0, 0, 1, TIGHT);

    /* the quaternion itself: 90 about Z is (0, 0, sin 45, cos 45), w last */
    axis_quat(q, 0, 0, 1, 90);
    assert_near(q[0], 0.0, TIGHT);
    assert_near(q[1], 0.0, TIGHT);
    assert_near(q[2], sqrt(0.5), TIGHT);
    assert_near(q[3], sqrt(0.5), TIGHT);
}

static void test_mul_order_and_conjugate(void **state)
{
    (void)state;
    double rz[4], rx[4], q[4], v[3];
    axis_quat(rz, 0, 0, 1, 90);
    axis_quat(rx, 1, 0, 0, 90);
    /* quat_mul(a, b) is "b first, then a": Rz·Rx turns x by Rx (stays x),
     * then by Rz (x -> y) */
    quat_mul(q, rz, rx);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 0, 1, 0, TIGHT);
    /* Rx·Rz turns x to y (Rz), then y to z (Rx) */
    quat_mul(q, rx, rz);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 0, 0, 1, TIGHT);
    /* output may alias an input */
    double alias[4];
    quat_copy(alias, rz);
    quat_mul(alias, alias, rx);
    quat_mul(q, rz, rx);
    for (int i = 0; i < 4; i++)
        assert_near(alias[i], q[i], 0.0);

    /* q* undoes q */
    double inverse[4], back[4];
    axis_quat(q, 0.6, 0.0, 0.8, 73);
    quat_conjugate(inverse, q);
    quat_mul(back, inverse, q);
    double identity[4];
    quat_identity(identity);
    assert_true(rotation_distance(back, identity) < TIGHT);

    /* normalise: scaled input comes back unit, zero gives the identity */
    double scaled[4] = {0.0, 0.0, 3.0, 4.0}, n[4];
    quat_normalize(n, scaled);
    assert_near(n[2], 0.6, TIGHT);
    assert_near(n[3], 0.8, TIGHT);
    double zero[4] = {0.0, 0.0, 0.0, 0.0};
    quat_normalize(n, zero);
    assert_near(n[3], 1.0, 0.0);
    assert_near(n[0] * n[0] + n[1] * n[1] + n[2] * n[2], 0.0, 0.0);
}

static void test_matrix_by_hand(void **state)
{
    (void)state;
    double q[4], m[9];
    /* row-major, acting on column vectors: columns are the images of x, y, z */
    axis_quat(q, 0, 0, 1, 90);
    quat_to_matrix(m, q);
    const double rz90[9] = {0, -1, 0, 1, 0, 0, 0, 0, 1};
    for (int i = 0; i < 9; i++)
        assert_near(m[i], rz90[i], TIGHT);
    axis_quat(q, 1, 0, 0, 90);
    quat_to_matrix(m, q);
    const double rx90[9] = {1, 0, 0, 0, 0, -1, 0, 1, 0};
    for (int i = 0; i < 9; i++)
        assert_near(m[i], rx90[i], TIGHT);
    /* 60 about Y: [[c,0,s],[0,1,0],[-s,0,c]] with c = 1/2, s = sqrt(3)/2 */
    axis_quat(q, 0, 1, 0, 60);
    quat_to_matrix(m, q);
    double c = 0.5, s = sqrt(3.0) / 2.0;
    const double ry60[9] = {c, 0, s, 0, 1, 0, -s, 0, c};
    for (int i = 0; i < 9; i++)
        assert_near(m[i], ry60[i], TIGHT);
}

/* ---- Euler ------------------------------------------------------------------ */

static void test_euler_order_parse(void **state)
{
    (void)state;
    euler_order order;
    assert_int_equal(euler_order_parse(&order, "ZXY"), 0);
    assert_int_equal(order.axis[0], 2);
    assert_int_equal(order.axis[1], 0);
    assert_int_equal(order.axis[2], 1);
    assert_int_equal(euler_order_parse(&order, "yzx"), 0);
    assert_int_equal(order.axis[0], 1);
    assert_int_equal(order.axis[1], 2);
    assert_int_equal(order.axis[2], 0);
    assert_int_equal(euler_order_parse(&order, "XXY"), -1);
    assert_int_equal(euler_order_parse(&order, "XY"), -1);
    assert_int_equal(euler_order_parse(&order, "XYZW"), -1);
    assert_int_equal(euler_order_parse(&order, "XYW"), -1);
    assert_int_equal(euler_order_parse(&order, ""), -1);
}

static void test_euler_composition_by_hand(void **state)
{
    (void)state;
    double q[4], v[3];
    /* ZXY (90, 90, 0) = Rz(90)·Rx(90): x -Rx-> x -Rz-> y.
     * (The reverse product Rx·Rz would give z.) */
    euler_quat(q, "ZXY", 90, 90, 0);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 0, 1, 0, TIGHT);
    /* ZXY (0, 90, 90) = Rx(90)·Ry(90): x -Ry-> -z -Rx-> y.
     * (Ry·Rx would give -z.) */
    euler_quat(q, "ZXY", 0, 90, 90);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 0, 1, 0, TIGHT);
    /* ZXY (90, 90, 90): x -Ry-> -z -Rx-> y -Rz-> -x */
    euler_quat(q, "ZXY", 90, 90, 90);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, -1, 0, 0, TIGHT);
    /* ... and y -Ry-> y -Rx-> z -Rz-> z */
    rotate(v, q, 0, 1, 0);
    assert_vec3_near(v, 0, 0, 1, TIGHT);
    /* XYZ (90, 0, 90) = Rx·Rz: x -Rz-> y -Rx-> z (Rz·Rx would give y) */
    euler_quat(q, "XYZ", 90, 0, 90);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, 0, 0, 1, TIGHT);
    /* YXZ (0, 90, 30) = Rx(90)·Rz(30): x -Rz-> (c, s, 0) -Rx-> (c, 0, s)
     * with c = cos 30, s = sin 30 */
    euler_quat(q, "YXZ", 0, 90, 30);
    rotate(v, q, 1, 0, 0);
    assert_vec3_near(v, sqrt(3.0) / 2.0, 0, 0.5, TIGHT);
    /* ZYX (45, -90, 0) = Rz(45)·Ry(-90): z -Ry(-90)-> -x -Rz(45)-> (-c, -c, 0)
     * with c = cos 45 */
    euler_quat(q, "ZYX", 45, -90, 0);
    rotate(v, q, 0, 0, 1);
    assert_vec3_near(v, -sqrt(0.5), -sqrt(0.5), 0, TIGHT);
    /* a single axis equals the axis-angle rotation */
    double r[4];
    euler_quat(q, "XZY", 0, 37, 0);
    axis_quat(r, 0, 0, 1, 37);
    assert_true(rotation_distance(q, r) < TIGHT);
}

static const char *const ALL_ORDERS[6] = {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"};

/* The difference of two angles in degrees, folded into [-180, 180]. */
static double angle_difference(double a, double b)
{
    double d = fmod(a - b, 360.0);
    if (d > 180.0)
        d -= 360.0;
    if (d < -180.0)
        d += 360.0;
    return d;
}

static void check_angle_ranges(const double angles[3])
{
    assert_true(angles[0] > -180.0 - 1e-9 && angles[0] <= 180.0 + 1e-9);
    assert_true(angles[1] >= -90.0 - 1e-9 && angles[1] <= 90.0 + 1e-9);
    assert_true(angles[2] > -180.0 - 1e-9 && angles[2] <= 180.0 + 1e-9);
}

static void test_euler_round_trip_random(void **state)
{
    (void)state;
    uint64_t rng = 0x9E3779B97F4A7C15u;
    double worst_rotation = 0.0, worst_angle = 0.0;
    for (int o = 0; o < 6; o++) {
        euler_order order;
        assert_int_equal(euler_order_parse(&order, ALL_ORDERS[o]), 0);
        for (int i = 0; i < 3000; i++) {
            double angles[3] = {
                support_random_range(&rng, -179.0, 179.0),
                support_random_range(&rng, -89.0, 89.0),
                support_random_range(&rng, -179.0, 179.0),
            };
            double q[4], back_angles[3], back[4];
            quat_from_euler_deg(q, &order, angles);
            assert_near(quat_norm(q), 1.0, TIGHT);
            quat_to_euler_deg(back_angles, q, &order);
            assert_true(all_finite(back_angles, 3));
            check_angle_ranges(back_angles);
            quat_from_euler_deg(back, &order, back_angles);
            double d = rotation_distance(q, back);
            if (d > worst_rotation)
                worst_rotation = d;
            /* away from gimbal lock the decomposition is unique */
            for (int k = 0; k < 3; k++) {
                double e = fabs(angle_difference(back_angles[k], angles[k]));
                if (e > worst_angle)
                    worst_angle = e;
            }
            if (d > 1e-12 || worst_angle > 1e-9)
                fail_msg("order %s angles (%.17g, %.17g, %.17g) came back as "
                         "(%.17g, %.17g, %.17g), rotation error %g",
                         ALL_ORDERS[o], angles[0], angles[1], angles[2],
                         back_angles[0], back_angles[1], back_angles[2], d);
        }
    }
    print_message("euler round trip, random: worst rotation error %.3g, worst angle error %.3g deg\n",
                  worst_rotation, worst_angle);
}

/* Middle angle exactly +-90, and a quaternion built directly at the lock
 * (not through the Euler functions): only a +- c is defined there. */
static void test_euler_round_trip_gimbal_lock(void **state)
{
    (void)state;
    uint64_t rng = 0xD1B54A32D192ED03u;
    double worst = 0.0;
    for (int o = 0; o < 6; o++) {
        euler_order order;
        assert_int_equal(euler_order_parse(&order, ALL_ORDERS[o]), 0);
        for (int i = 0; i < 2000; i++) {
            double angles[3] = {
                support_random_range(&rng, -180.0, 180.0),
                i % 2 ? 90.0 : -90.0,
                support_random_range(&rng, -180.0, 180.0),
            };
            if (i < 8) { /* round values too: 0, 90, 180 around the lock */
                angles[0] = 90.0 * (i % 4) - 90.0;
                angles[2] = i < 4 ? 0.0 : 45.0;
            }
            double q[4], back_angles[3], back[4];
            quat_from_euler_deg(q, &order, angles);
            quat_to_euler_deg(back_angles, q, &order);
            assert_true(all_finite(back_angles, 3));
            check_angle_ranges(back_angles);
            assert_near(fabs(back_angles[1]), 90.0, 1e-6);
            quat_from_euler_deg(back, &order, back_angles);
            double d = rotation_distance(q, back);
            if (d > worst)
                worst = d;
            if (!(d < 1e-9))
                fail_msg("gimbal lock: order %s angles (%.17g, %.17g, %.17g) came back as "
                         "(%.17g, %.17g, %.17g), rotation error %g",
                         ALL_ORDERS[o], angles[0], angles[1], angles[2],
                         back_angles[0], back_angles[1], back_angles[2], d);
        }
    }
    print_message("euler round trip at gimbal lock: worst rotation error %.3g\n", worst);
}

/* Middle angle a hair away from +-90: the decomposition must still give
 * back the same rotation (to 1e-9, a millionth of a millimetre on a
 * one-metre bone). */
static void test_euler_round_trip_near_gimbal_lock(void **state)
{
    (void)state;
    static const double offsets_deg[] = {1e-2, 1e-4, 1e-5, 1e-6, 1e-7, 3e-8, 1e-8, 1e-9, 1e-11};
    uint64_t rng = 0x2545F4914F6CDD1Du;
    double worst = 0.0;
    const char *worst_order = "";
    double worst_angles[3] = {0, 0, 0};
    for (int o = 0; o < 6; o++) {
        euler_order order;
        assert_int_equal(euler_order_parse(&order, ALL_ORDERS[o]), 0);
        for (size_t k = 0; k < sizeof offsets_deg / sizeof offsets_deg[0]; k++) {
            for (int i = 0; i < 200; i++) {
                double middle = (i % 2 ? 90.0 : -90.0) + (i % 4 < 2 ? -1.0 : 1.0) * offsets_deg[k];
                double angles[3] = {
                    support_random_range(&rng, -180.0, 180.0),
                    middle,
                    support_random_range(&rng, -180.0, 180.0),
                };
                double q[4], back_angles[3], back[4];
                quat_from_euler_deg(q, &order, angles);
                quat_to_euler_deg(back_angles, q, &order);
                assert_true(all_finite(back_angles, 3));
                check_angle_ranges(back_angles);
                quat_from_euler_deg(back, &order, back_angles);
                double d = rotation_distance(q, back);
                if (d > worst) {
                    worst = d;
                    worst_order = ALL_ORDERS[o];
                    memcpy(worst_angles, angles, sizeof worst_angles);
                }
            }
        }
    }
    print_message("euler round trip near gimbal lock: worst rotation error %.3g "
                  "(order %s, angles %.17g %.17g %.17g)\n",
                  worst, worst_order, worst_angles[0], worst_angles[1], worst_angles[2]);
    assert_true(worst < 1e-9);
}

/* ---- slerp ------------------------------------------------------------------ */

static void test_slerp_endpoints_and_midpoints(void **state)
{
    (void)state;
    double a[4], b[4], q[4], expected[4];
    euler_quat(a, "ZXY", 10, -20, 30);
    euler_quat(b, "XYZ", -70, 40, 100);
    quat_slerp(q, a, b, 0.0);
    for (int i = 0; i < 4; i++)
        assert_near(q[i], a[i], TIGHT);
    quat_slerp(q, a, b, 1.0);
    assert_true(rotation_distance(q, b) < TIGHT);

    /* identity -> 90 about Z: halfway is 45 about Z, (0, 0, sin 22.5, cos 22.5) */
    double identity[4];
    quat_identity(identity);
    axis_quat(b, 0, 0, 1, 90);
    quat_slerp(q, identity, b, 0.5);
    assert_near(q[0], 0.0, TIGHT);
    assert_near(q[1], 0.0, TIGHT);
    assert_near(q[2], sin(22.5 * BVHD_DEG_TO_RAD), TIGHT);
    assert_near(q[3], cos(22.5 * BVHD_DEG_TO_RAD), TIGHT);

    /* a quarter of the way from identity to 120 about X is 30 about X */
    axis_quat(b, 1, 0, 0, 120);
    quat_slerp(q, identity, b, 0.25);
    axis_quat(expected, 1, 0, 0, 30);
    assert_true(rotation_distance(q, expected) < TIGHT);
    assert_near(quat_norm(q), 1.0, TIGHT);

    /* constant angular speed: between 20 and 160 about Y, t = 0.1 is 34 */
    axis_quat(a, 0, 1, 0, 20);
    axis_quat(b, 0, 1, 0, 160);
    quat_slerp(q, a, b, 0.1);
    axis_quat(expected, 0, 1, 0, 34);
    assert_true(rotation_distance(q, expected) < TIGHT);

    /* nearly equal inputs (the linear fallback) */
    axis_quat(a, 0, 0, 1, 1.0);
    axis_quat(b, 0, 0, 1, 1.02);
    quat_slerp(q, a, b, 0.5);
    axis_quat(expected, 0, 0, 1, 1.01);
    assert_true(rotation_distance(q, expected) < 1e-10);
    assert_near(quat_norm(q), 1.0, TIGHT);

    /* equal inputs, and output aliasing the first input */
    quat_copy(q, a);
    quat_slerp(q, q, a, 0.7);
    assert_true(rotation_distance(q, a) < TIGHT);
}

static void test_slerp_shortest_arc(void **state)
{
    (void)state;
    double identity[4], b[4], negated[4], q[4], expected[4];
    quat_identity(identity);
    /* -q is the same rotation as q: the path must not change */
    axis_quat(b, 0, 0, 1, 90);
    for (int i = 0; i < 4; i++)
        negated[i] = -b[i];
    quat_slerp(q, identity, negated, 0.5);
    axis_quat(expected, 0, 0, 1, 45);
    assert_true(rotation_distance(q, expected) < TIGHT);
    /* 200 about Z is -160 about Z: the short way, halfway is -80 (not +100) */
    axis_quat(b, 0, 0, 1, 200);
    assert_true(b[3] < 0.0);
    quat_slerp(q, identity, b, 0.5);
    axis_quat(expected, 0, 0, 1, -80);
    assert_true(rotation_distance(q, expected) < TIGHT);
    quat_slerp(q, identity, b, 0.25);
    axis_quat(expected, 0, 0, 1, -40);
    assert_true(rotation_distance(q, expected) < TIGHT);
}

/* ---- from_to ---------------------------------------------------------------- */

/* q must turn the direction of `from` onto the direction of `to`, be unit
 * and finite, and turn by the angle between them about their common normal. */
static void check_from_to(const double from[3], const double to[3], double tolerance)
{
    double q[4];
    quat_from_to(q, from, to);
    if (!all_finite(q, 4))
        fail_msg("quat_from_to((%g %g %g), (%g %g %g)) is not finite", from[0], from[1],
                 from[2], to[0], to[1], to[2]);
    assert_near(quat_norm(q), 1.0, 1e-12);
    double f[3], t[3], turned[3];
    vec3_scale(f, from, 1.0 / vec3_length(from));
    vec3_scale(t, to, 1.0 / vec3_length(to));
    quat_rotate(turned, q, f);
    double miss = vec3_distance(turned, t);
    if (!(miss <= tolerance))
        fail_msg("quat_from_to((%.17g %.17g %.17g), (%.17g %.17g %.17g)) turns from to "
                 "(%.17g %.17g %.17g), %.3g away from to",
                 from[0], from[1], from[2], to[0], to[1], to[2],
                 turned[0], turned[1], turned[2], miss);
    /* shortest: the turn angle equals the angle between the directions */
    double between = atan2(vec3_length((double[3]){f[1] * t[2] - f[2] * t[1],
                                                     f[2] * t[0] - f[0] * t[2],
                                                     f[0] * t[1] - f[1] * t[0]}),
                           vec3_dot(f, t));
    double turn = 2.0 * atan2(sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), fabs(q[3]));
    assert_near(turn, between, 1e-9);
}

static void test_from_to(void **state)
{
    (void)state;
    /* parallel, different lengths: no turn */
    double from[3] = {1, 2, 3}, to[3] = {2, 4, 6}, q[4], v[3];
    quat_from_to(q, from, to);
    rotate(v, q, 0.3, -0.7, 0.2);
    assert_vec3_near(v, 0.3, -0.7, 0.2, TIGHT);
    check_from_to(from, to, TIGHT);

    /* by hand: x onto y is 90 about z */
    double x[3] = {1, 0, 0}, y[3] = {0, 5, 0};
    quat_from_to(q, x, y);
    double expected[4];
    axis_quat(expected, 0, 0, 1, 90);
    assert_true(rotation_distance(q, expected) < TIGHT);

    /* random pairs */
    uint64_t rng = 0x853C49E6748FEA9Bu;
    for (int i = 0; i < 2000; i++) {
        double a[3], b[3];
        for (int k = 0; k < 3; k++) {
            a[k] = support_random_range(&rng, -1, 1);
            b[k] = support_random_range(&rng, -1, 1);
        }
        if (vec3_length(a) < 1e-3 || vec3_length(b) < 1e-3)
            continue;
        check_from_to(a, b, 1e-12);
    }
}

static void test_from_to_anti_parallel(void **state)
{
    (void)state;
    static const double directions[][3] = {
        {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {-1, 0, 0}, {0, -1, 0}, {0, 0, -1},
        {1, 2, 3}, {0.95, 0.1, 0.3}, {1e-3, 1, 0}, {0.9, 0.43588989435406733, 0},
        {1e-100, 0, 1e-100}, {3e5, -2e5, 1e5},
    };
    for (size_t i = 0; i < sizeof directions / sizeof directions[0]; i++) {
        double to[3];
        vec3_scale(to, directions[i], -2.5);
        check_from_to(directions[i], to, 1e-12);
        double q[4];
        quat_from_to(q, directions[i], to);
        assert_near(q[3], 0.0, 1e-12); /* a half turn */
    }
}

/* Nearly anti-parallel, but not exactly: the rotation must still land on
 * `to`, not on -from. */
static void test_from_to_nearly_anti_parallel(void **state)
{
    (void)state;
    static const double gaps[] = {1e-2, 1e-3, 1e-4, 1e-5, 1e-6};
    for (size_t i = 0; i < sizeof gaps / sizeof gaps[0]; i++) {
        double from[3] = {1, 0, 0};
        double to[3] = {-cos(gaps[i]), sin(gaps[i]), 0};
        check_from_to(from, to, 1e-9);
        double from2[3] = {0.2, 0.3, -0.9};
        double side[3] = {0.3, -0.2, 0.0}; /* perpendicular to from2 */
        double to2[3];
        for (int k = 0; k < 3; k++)
            to2[k] = -from2[k] + gaps[i] * side[k];
        check_from_to(from2, to2, 1e-9);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_quarter_turns_by_hand),
        cmocka_unit_test(test_mul_order_and_conjugate),
        cmocka_unit_test(test_matrix_by_hand),
        cmocka_unit_test(test_euler_order_parse),
        cmocka_unit_test(test_euler_composition_by_hand),
        cmocka_unit_test(test_euler_round_trip_random),
        cmocka_unit_test(test_euler_round_trip_gimbal_lock),
        cmocka_unit_test(test_euler_round_trip_near_gimbal_lock),
        cmocka_unit_test(test_slerp_endpoints_and_midpoints),
        cmocka_unit_test(test_slerp_shortest_arc),
        cmocka_unit_test(test_from_to),
        cmocka_unit_test(test_from_to_anti_parallel),
        cmocka_unit_test(test_from_to_nearly_anti_parallel),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
