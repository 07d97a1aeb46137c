/* quat.c - the quaternion functions too large to inline. */
#include "quat.h"

void quat_slerp(double dst[4], const double a[4], const double b[4], double t)
{
    double cos_theta = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    double sign = 1.0;
    if (cos_theta < 0.0) { /* q and -q are the same rotation: take the short arc */
        cos_theta = -cos_theta;
        sign = -1.0;
    }
    double wa, wb;
    if (cos_theta > 0.9995) {
        wa = 1.0 - t;
        wb = t;
    } else {
        double theta = acos(cos_theta);
        double inv_sin = 1.0 / sin(theta);
        wa = sin((1.0 - t) * theta) * inv_sin;
        wb = sin(t * theta) * inv_sin;
    }
    wb *= sign;
    double q[4] = {
        wa * a[0] + wb * b[0], wa * a[1] + wb * b[1],
        wa * a[2] + wb * b[2], wa * a[3] + wb * b[3],
    };
    quat_normalize(dst, q);
}

/* Minimal rotation between unit vectors that are not nearly opposite:
 * q = (f × u, 1 + f·u) normalised, with 1 + f·u taken as |f + u|² / 2,
 * which stays accurate as the angle grows toward a half turn. */
static void from_to_unit(double dst[4], const double f[3], const double u[3])
{
    double c[3], h[3];
    vec3_cross(c, f, u);
    vec3_add(h, f, u);
    double q[4] = {c[0], c[1], c[2], 0.5 * vec3_dot(h, h)};
    quat_normalize(dst, q);
}

void quat_from_to(double dst[4], const double from[3], const double to[3])
{
    double lf = vec3_length(from), lt = vec3_length(to);
    if (!(lf > 0.0) || !(lt > 0.0)) {
        quat_identity(dst);
        return;
    }
    double f[3], u[3];
    vec3_scale(f, from, 1.0 / lf);
    vec3_scale(u, to, 1.0 / lt);
    double d = vec3_dot(f, u);
    if (d >= 0.0) {
        from_to_unit(dst, f, u);
        return;
    }
    /* wider than a right angle: axis f × u and angle atan2(|f × u|, f·u),
     * both accurate up to a half turn; exactly opposite vectors (no axis)
     * take a half turn about any axis perpendicular to f */
    double axis[3];
    vec3_cross(axis, f, u);
    double la = vec3_length(axis);
    if (la > 1e-12) {
        vec3_scale(axis, axis, 1.0 / la);
        quat_from_axis_angle(dst, axis, atan2(la, d));
        return;
    }
    double ref[3] = {1.0, 0.0, 0.0};
    if (fabs(f[0]) > 0.9)
        vec3_set(ref, 0.0, 1.0, 0.0);
    vec3_cross(axis, f, ref);
    vec3_scale(axis, axis, 1.0 / vec3_length(axis));
    quat_from_axis_angle(dst, axis, BVHD_PI);
}

int euler_order_parse(euler_order *dst, const char *text)
{
    int seen = 0;
    for (int i = 0; i < 3; i++) {
        char c = text[i];
        int axis;
        if (c == 'X' || c == 'x') axis = 0;
        else if (c == 'Y' || c == 'y') axis = 1;
        else if (c == 'Z' || c == 'z') axis = 2;
        else return -1;
        if (seen & (1 << axis))
            return -1;
        seen |= 1 << axis;
        dst->axis[i] = (unsigned char)axis;
    }
    return text[3] == '\0' ? 0 : -1;
}

void quat_from_euler_deg(double dst[4], const euler_order *order, const double angles_deg[3])
{
    double q[4];
    quat_identity(q);
    for (int i = 0; i < 3; i++) {
        double half = 0.5 * angles_deg[i] * BVHD_DEG_TO_RAD;
        double r[4] = {0.0, 0.0, 0.0, cos(half)};
        r[order->axis[i]] = sin(half);
        quat_mul(q, q, r);
    }
    quat_copy(dst, q);
}

void quat_to_matrix(double m[9], const double q[4])
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    m[0] = 1.0 - 2.0 * (y * y + z * z);
    m[1] = 2.0 * (x * y - z * w);
    m[2] = 2.0 * (x * z + y * w);
    m[3] = 2.0 * (x * y + z * w);
    m[4] = 1.0 - 2.0 * (x * x + z * z);
    m[5] = 2.0 * (y * z - x * w);
    m[6] = 2.0 * (x * z - y * w);
    m[7] = 2.0 * (y * z + x * w);
    m[8] = 1.0 - 2.0 * (x * x + y * y);
}

void quat_to_euler_deg(double angles_deg[3], const double q[4], const euler_order *order)
{
    /* For R = Ri(a)·Rj(b)·Rk(c) with i, j, k distinct and s = +1 for an
     * even permutation of (x, y, z), -1 for an odd one:
     *   M[i][k] = s·sin b,   a = atan2(-s·M[j][k], M[k][k]).
     * c is then read from the residual rotation (Ri(a)·Rj(b))⁻¹·q, a pure
     * turn about axis k: unlike the matrix entries for c, which shrink with
     * cos b, the residual stays well conditioned near gimbal lock, and it
     * absorbs any rounding in a. At lock (cos b = 0) a takes all of a ± c. */
    double m[9];
    double n[4];
    quat_normalize(n, q);
    quat_to_matrix(m, n);
    int i = order->axis[0], j = order->axis[1], k = order->axis[2];
    double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;
#define M(r, c) m[(r) * 3 + (c)]
    double sin_b = s * M(i, k);
    double cos_b = sqrt(M(i, i) * M(i, i) + M(i, j) * M(i, j));
    double b = atan2(sin_b, cos_b);
    double a;
    if (cos_b > 1e-12)
        a = atan2(-s * M(j, k), M(k, k));
    else
        a = atan2(s * M(k, j), M(j, j));
#undef M
    double qa[4] = {0.0, 0.0, 0.0, cos(0.5 * a)}, qb[4] = {0.0, 0.0, 0.0, cos(0.5 * b)};
    qa[i] = sin(0.5 * a);
    qb[j] = sin(0.5 * b);
    double ab[4], inv[4], residual[4];
    quat_mul(ab, qa, qb);
    quat_conjugate(inv, ab);
    quat_mul(residual, inv, n);
    double c = 2.0 * atan2(residual[k], residual[3]);
    if (c > BVHD_PI)
        c -= 2.0 * BVHD_PI;
    if (c <= -BVHD_PI)
        c += 2.0 * BVHD_PI;
    angles_deg[0] = a * BVHD_RAD_TO_DEG;
    angles_deg[1] = b * BVHD_RAD_TO_DEG;
    angles_deg[2] = c * BVHD_RAD_TO_DEG;
}
