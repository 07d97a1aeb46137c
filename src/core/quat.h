/* quat.h - 3-vectors and unit quaternions in double precision.
 *
 * Conventions used everywhere in bvhd:
 *   - a vector is double[3] (x, y, z);
 *   - a quaternion is double[4] in the order [x, y, z, w], w the scalar;
 *   - rotations act on column vectors, q ⊗ v ⊗ q*; quat_mul(a, b) is the
 *     rotation "b first, then a", the same as matrix product A·B;
 *   - Euler angles are in DEGREES in the public Euler functions, composed
 *     intrinsically in the order listed: order "ZXY" means R = Rz·Rx·Ry,
 *     exactly as a BVH CHANNELS line "Zrotation Xrotation Yrotation" means.
 *
 * Small functions are static inline: they sit on the FK hot path. Output
 * pointers may alias inputs.
 */
#ifndef BVHD_CORE_QUAT_H
#define BVHD_CORE_QUAT_H

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define BVHD_PI 3.14159265358979323846
#define BVHD_DEG_TO_RAD (BVHD_PI / 180.0)
#define BVHD_RAD_TO_DEG (180.0 / BVHD_PI)

/* ---- vectors ---------------------------------------------------------- */

/* Whether the `count` doubles at a and b are the same bits (no early exit:
 * callers compare vectors of 3 or 4). */
static inline bool doubles_same_bits(const double *a, const double *b, size_t count)
{
    uint64_t differ = 0;
    for (size_t i = 0; i < count; i++) {
        uint64_t x, y;
        memcpy(&x, &a[i], sizeof x);
        memcpy(&y, &b[i], sizeof y);
        differ |= x ^ y;
    }
    return differ == 0;
}

static inline void vec3_set(double dst[3], double x, double y, double z)
{
    dst[0] = x; dst[1] = y; dst[2] = z;
}
static inline void vec3_copy(double dst[3], const double a[3])
{
    dst[0] = a[0]; dst[1] = a[1]; dst[2] = a[2];
}
static inline void vec3_add(double dst[3], const double a[3], const double b[3])
{
    dst[0] = a[0] + b[0]; dst[1] = a[1] + b[1]; dst[2] = a[2] + b[2];
}
static inline void vec3_sub(double dst[3], const double a[3], const double b[3])
{
    dst[0] = a[0] - b[0]; dst[1] = a[1] - b[1]; dst[2] = a[2] - b[2];
}
static inline void vec3_scale(double dst[3], const double a[3], double s)
{
    dst[0] = a[0] * s; dst[1] = a[1] * s; dst[2] = a[2] * s;
}
static inline double vec3_dot(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
static inline void vec3_cross(double dst[3], const double a[3], const double b[3])
{
    double x = a[1] * b[2] - a[2] * b[1];
    double y = a[2] * b[0] - a[0] * b[2];
    double z = a[0] * b[1] - a[1] * b[0];
    dst[0] = x; dst[1] = y; dst[2] = z;
}
static inline double vec3_length(const double a[3])
{
    return sqrt(vec3_dot(a, a));
}
static inline double vec3_distance(const double a[3], const double b[3])
{
    double d[3];
    vec3_sub(d, a, b);
    return vec3_length(d);
}
/* Linear interpolation a + (b - a)·t. */
static inline void vec3_lerp(double dst[3], const double a[3], const double b[3], double t)
{
    dst[0] = a[0] + (b[0] - a[0]) * t;
    dst[1] = a[1] + (b[1] - a[1]) * t;
    dst[2] = a[2] + (b[2] - a[2]) * t;
}

/* ---- quaternions ------------------------------------------------------ */

static inline void quat_identity(double q[4])
{
    q[0] = 0.0; q[1] = 0.0; q[2] = 0.0; q[3] = 1.0;
}
static inline void quat_copy(double dst[4], const double q[4])
{
    dst[0] = q[0]; dst[1] = q[1]; dst[2] = q[2]; dst[3] = q[3];
}
/* Hamilton product a·b: rotate by b, then by a. */
static inline void quat_mul(double dst[4], const double a[4], const double b[4])
{
    double x = a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1];
    double y = a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0];
    double z = a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3];
    double w = a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2];
    dst[0] = x; dst[1] = y; dst[2] = z; dst[3] = w;
}
/* Conjugate: the inverse of a unit quaternion. */
static inline void quat_conjugate(double dst[4], const double q[4])
{
    dst[0] = -q[0]; dst[1] = -q[1]; dst[2] = -q[2]; dst[3] = q[3];
}
/* Rotate vector v by unit quaternion q (v' = q v q*), via the
 * t = 2 q.xyz × v form (15 multiplies, no normalisation). */
static inline void quat_rotate(double dst[3], const double q[4], const double v[3])
{
    double tx = 2.0 * (q[1] * v[2] - q[2] * v[1]);
    double ty = 2.0 * (q[2] * v[0] - q[0] * v[2]);
    double tz = 2.0 * (q[0] * v[1] - q[1] * v[0]);
    double x = v[0] + q[3] * tx + (q[1] * tz - q[2] * ty);
    double y = v[1] + q[3] * ty + (q[2] * tx - q[0] * tz);
    double z = v[2] + q[3] * tz + (q[0] * ty - q[1] * tx);
    dst[0] = x; dst[1] = y; dst[2] = z;
}
/* Scale q to unit length; a zero quaternion becomes the identity. */
static inline void quat_normalize(double dst[4], const double q[4])
{
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (n < 1e-300) {
        quat_identity(dst);
        return;
    }
    double s = 1.0 / n;
    dst[0] = q[0] * s; dst[1] = q[1] * s; dst[2] = q[2] * s; dst[3] = q[3] * s;
}
/* Rotation of angle_rad about a unit axis. */
static inline void quat_from_axis_angle(double dst[4], const double axis[3], double angle_rad)
{
    double s = sin(0.5 * angle_rad);
    dst[0] = axis[0] * s; dst[1] = axis[1] * s; dst[2] = axis[2] * s;
    dst[3] = cos(0.5 * angle_rad);
}

/* Spherical linear interpolation along the shorter arc, t in [0, 1];
 * falls back to normalised linear interpolation for nearly equal inputs. */
void quat_slerp(double dst[4], const double a[4], const double b[4], double t);

/* The shortest rotation taking direction `from` onto direction `to` (both
 * non-zero, need not be unit). Parallel input gives the identity;
 * anti-parallel input gives a half turn about an axis perpendicular to
 * `from`. Never produces NaN for finite non-zero input. */
void quat_from_to(double dst[4], const double from[3], const double to[3]);

/* Axis index of an Euler order letter: 'X' 0, 'Y' 1, 'Z' 2. */
typedef struct {
    unsigned char axis[3]; /* axes in composition order, each 0..2 */
} euler_order;

/* Parse "XYZ", "zxy", ... (three distinct letters). Returns 0 or -1. */
int euler_order_parse(euler_order *dst, const char *text);

/* q = R(axis[0], a0) · R(axis[1], a1) · R(axis[2], a2); angles in degrees. */
void quat_from_euler_deg(double dst[4], const euler_order *order, const double angles_deg[3]);

/* Inverse of quat_from_euler_deg for an order of three distinct axes:
 * angles in degrees with the middle angle in [-90, 90] and the others in
 * (-180, 180]. At gimbal lock the third angle is 0. */
void quat_to_euler_deg(double angles_deg[3], const double q[4], const euler_order *order);

/* 3×3 row-major rotation matrix of a unit quaternion. */
void quat_to_matrix(double m[9], const double q[4]);

#endif
