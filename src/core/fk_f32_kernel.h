/* fk_f32_kernel.h - the float32 whole-clip FK block, written once for any
 * vector width (internal to fk_f32.c, which includes it once per width).
 *
 * Before including, fk_f32.c defines:
 *   KW          lanes (frames) per vector: 8 (AVX2) or 16 (AVX-512)
 *   KTARGET     the function attribute that enables the instruction set
 *   KNAME(x)    x with the width's suffix (x##_avx2, x##_avx512)
 *   KFMA(a,b,c) a·b + c rounded once (the width's FMA intrinsic)
 *
 * Structure of arrays across frames: every value (a channel's angle, a
 * quaternion component, a position coordinate) is one vector holding it for
 * KW frames. Per block of KW frames:
 *   1. the block's MOTION values are copied, as float32, channel-major into
 *      `lanes` (one row of KW floats per channel);
 *   2. per joint, root to leaves: each rotation channel's half-angle sin
 *      and cos by polynomial (no table: gathers are slow), the first two
 *      single-axis factors multiplied with 4 products instead of 16, then
 *      Q_i = Q_parent · R_i and P_i = P_parent + Q_parent · L_i from the
 *      parent's state on a depth stack;
 *   3. the joint's position (and, when asked, orientation) lanes are written
 *      to each frame's row.
 * Returns nonzero when a lane's angle is outside the polynomial's range
 * (|a| >= FK_F32_ANGLE_LIMIT or NaN): the caller redoes that block.
 */

typedef float KNAME(vf) __attribute__((vector_size(4 * KW)));
typedef int32_t KNAME(vi) __attribute__((vector_size(4 * KW)));
#define VF KNAME(vf)
#define VI KNAME(vi)

typedef struct {
    VF q[4]; /* global orientation [x, y, z, w] */
    VF p[3]; /* global position */
} KNAME(state);

static inline KTARGET VF KNAME(splat)(float value)
{
    VF zero = {0};
    return zero + value; /* a scalar operand is broadcast to every lane */
}

/* The 8x8 transpose of rows[0..7] (8 floats each) into cols[0..7]. */
static inline KTARGET void KNAME(transpose8)(const __m256 rows[8], __m256 cols[8])
{
    __m256 t[8], u[8];
    for (int h = 0; h < 8; h += 4) {
        t[h + 0] = _mm256_unpacklo_ps(rows[h + 0], rows[h + 1]);
        t[h + 1] = _mm256_unpackhi_ps(rows[h + 0], rows[h + 1]);
        t[h + 2] = _mm256_unpacklo_ps(rows[h + 2], rows[h + 3]);
        t[h + 3] = _mm256_unpackhi_ps(rows[h + 2], rows[h + 3]);
        u[h + 0] = _mm256_shuffle_ps(t[h + 0], t[h + 2], 0x44); /* columns 0 and 4 */
        u[h + 1] = _mm256_shuffle_ps(t[h + 0], t[h + 2], 0xEE); /* 1 and 5 */
        u[h + 2] = _mm256_shuffle_ps(t[h + 1], t[h + 3], 0x44); /* 2 and 6 */
        u[h + 3] = _mm256_shuffle_ps(t[h + 1], t[h + 3], 0xEE); /* 3 and 7 */
    }
    for (int k = 0; k < 4; k++) {
        cols[k] = _mm256_permute2f128_ps(u[k], u[k + 4], 0x20);
        cols[k + 4] = _mm256_permute2f128_ps(u[k], u[k + 4], 0x31);
    }
}

/* The block's MOTION values as float32, channel-major: lanes[c·KW + i] is
 * channel c of frame i (rows[i]). 8x8 tiles through registers, the last
 * channel_count mod 8 channels one by one. */
static inline KTARGET void KNAME(load_lanes)(const double *const rows[KW], size_t channels,
                                             float *lanes)
{
    size_t c = 0;
    for (; c + 8 <= channels; c += 8)
        for (int g = 0; g < KW; g += 8) {
            __m256 in[8], out[8];
            for (int i = 0; i < 8; i++) {
                __m128 lo = _mm256_cvtpd_ps(_mm256_loadu_pd(rows[g + i] + c));
                __m128 hi = _mm256_cvtpd_ps(_mm256_loadu_pd(rows[g + i] + c + 4));
                in[i] = _mm256_insertf128_ps(_mm256_castps128_ps256(lo), hi, 1);
            }
            KNAME(transpose8)(in, out);
            for (int k = 0; k < 8; k++)
                _mm256_storeu_ps(lanes + (c + (size_t)k) * KW + g, out[k]);
        }
    for (; c < channels; c++)
        for (int i = 0; i < KW; i++)
            lanes[c * KW + (size_t)i] = (float)rows[i][c];
}

/* Output staging: up to 8 vectors (consecutive floats of every frame's
 * row, from `column` on) wait here and go out as 8x8 transposed tiles. */
typedef struct {
    float rows[8][KW];
    int count;
    size_t column;
} KNAME(tile);

static inline KTARGET void KNAME(tile_flush)(KNAME(tile) *tile, float *const out[KW])
{
    if (tile->count == 8) {
        for (int g = 0; g < KW; g += 8) {
            __m256 in[8], cols[8];
            for (int k = 0; k < 8; k++)
                in[k] = _mm256_loadu_ps(tile->rows[k] + g);
            KNAME(transpose8)(in, cols);
            for (int i = 0; i < 8; i++)
                _mm256_storeu_ps(out[g + i] + tile->column, cols[i]);
        }
    } else {
        for (int i = 0; i < KW; i++)
            for (int k = 0; k < tile->count; k++)
                out[i][tile->column + (size_t)k] = tile->rows[k][i];
    }
    tile->column += (size_t)tile->count;
    tile->count = 0;
}

static inline KTARGET void KNAME(tile_push)(KNAME(tile) *tile, VF value, float *const out[KW])
{
    memcpy(tile->rows[tile->count], &value, sizeof value);
    if (++tile->count == 8)
        KNAME(tile_flush)(tile, out);
}

/* sin and cos of half of `angle` (degrees, KW lanes). With n = round(a/180)
 * and d = a - 180 n (|d| <= 90), a/2 = 90 n + d/2: the polynomials give
 * sin and cos of x = d/2 in radians (|x| <= pi/4), and n mod 4 (the low
 * bits of the rounding's float) swaps and signs them. Lanes outside the
 * range set their bits in *bad. */
static inline KTARGET void KNAME(half_sincos)(VF angle, VF *sin_out, VF *cos_out, VI *bad)
{
    const VF magic = KNAME(splat)(FK_F32_ROUND_MAGIC);
    VI magnitude = (VI)angle & 0x7fffffff;
    *bad |= ~(magnitude < (VI)KNAME(splat)(FK_F32_ANGLE_LIMIT)); /* NaN's bits are larger */
    VF rounded = KFMA(angle, KNAME(splat)(1.0f / 180.0f), magic);
    VI quadrant = (VI)rounded;
    VF n = rounded - magic;
    VF d = KFMA(n, KNAME(splat)(-180.0f), angle);
    VF x = d * KNAME(splat)(FK_F32_HALF_DEG_TO_RAD);
    VF x2 = x * x;
    VF sp = KFMA(KFMA(KFMA(x2, KNAME(splat)(FK_F32_S7), KNAME(splat)(FK_F32_S5)), x2,
                      KNAME(splat)(FK_F32_S3)), x2 * x, x);
    VF cp = KFMA(KFMA(KFMA(KFMA(x2, KNAME(splat)(FK_F32_C8), KNAME(splat)(FK_F32_C6)), x2,
                           KNAME(splat)(FK_F32_C4)), x2, KNAME(splat)(-0.5f)), x2,
                 KNAME(splat)(1.0f));
    VI swap = -(quadrant & 1);
    VI s_bits = ((VI)sp & ~swap) | ((VI)cp & swap);
    VI c_bits = ((VI)cp & ~swap) | ((VI)sp & swap);
    *sin_out = (VF)(s_bits ^ ((quadrant << 30) & (int32_t)0x80000000));
    *cos_out = (VF)(c_bits ^ (((quadrant + 1) << 30) & (int32_t)0x80000000));
}

/* rotation · (s·axis, c), in place (clip_turn's formulas, with FMA). */
static inline KTARGET void KNAME(turn)(VF r[4], int channel, VF s, VF c)
{
    VF x = r[0], y = r[1], z = r[2], w = r[3];
    if (channel == BVH_XROTATION) {
        r[0] = KFMA(w, s, x * c); r[1] = KFMA(y, c, z * s);
        r[2] = KFMA(z, c, -(y * s)); r[3] = KFMA(w, c, -(x * s));
    } else if (channel == BVH_YROTATION) {
        r[0] = KFMA(x, c, -(z * s)); r[1] = KFMA(w, s, y * c);
        r[2] = KFMA(x, s, z * c); r[3] = KFMA(w, c, -(y * s));
    } else {
        r[0] = KFMA(x, c, y * s); r[1] = KFMA(y, c, -(x * s));
        r[2] = KFMA(w, s, z * c); r[3] = KFMA(w, c, -(z * s));
    }
}

/* One block of KW frames: `lanes` holds the block's channels (row c = the
 * KW frames' values of channel c), out_p[i] / out_q[i] frame i's rows
 * (out_q NULL: orientations are not written). Returns nonzero when a lane
 * needs the scalar path. */
static KTARGET int KNAME(block)(const bvh_clip *clip, const float *lanes,
                                float *const out_p[KW], float *const out_q[KW])
{
    KNAME(state) stack[FK_BLOCK_MAX_DEPTH];
    int path[FK_BLOCK_MAX_DEPTH];
    int top = -1;
    VI bad = {0};
    const VF zero = {0}, one = KNAME(splat)(1.0f);
    KNAME(tile) tile_p = {.count = 0, .column = 0}, tile_q = {.count = 0, .column = 0};
    for (int j = 0; j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        /* 1. the local pose */
        VF r[4] = {zero, zero, zero, one};
        VF l[3];
        for (int a = 0; a < 3; a++)
            l[a] = KNAME(splat)((float)joint->offset[a]);
        const float *values = lanes + (size_t)joint->channel_base * KW;
        int turned = 0, first_axis = 0;
        VF first_s = zero, first_c = one;
        for (int c = 0; c < joint->channel_count; c++) {
            int channel = joint->channels[c];
            VF value;
            memcpy(&value, values + (size_t)c * KW, sizeof value);
            if (channel < BVH_XROTATION) {
                l[channel] = value;
                continue;
            }
            VF s, k;
            KNAME(half_sincos)(value, &s, &k, &bad);
            int axis = channel - BVH_XROTATION;
            if (turned == 0) {
                first_axis = axis; first_s = s; first_c = k;
                r[axis] = s; r[3] = k;
            } else if (turned == 1 && axis != first_axis) {
                /* (s1 e1 + c1)(s2 e2 + c2) = c1 c2 + c1 s2 e2 + s1 c2 e1 + s1 s2 (e1 x e2) */
                int third = 3 - first_axis - axis;
                VF ss = first_s * s;
                r[3] = first_c * k;
                r[axis] = first_c * s;
                r[first_axis] = first_s * k;
                r[third] = (axis == (first_axis + 1) % 3) ? ss : -ss;
            } else {
                KNAME(turn)(r, channel, s, k);
            }
            turned++;
        }
        /* 2. the global pose, from the parent's on the depth stack */
        int parent = joint->parent;
        while (top >= 0 && path[top] != parent)
            top--;
        KNAME(state) *self = &stack[++top];
        path[top] = j;
        if (parent < 0) {
            for (int a = 0; a < 3; a++)
                self->p[a] = l[a];
            for (int a = 0; a < 4; a++)
                self->q[a] = r[a];
        } else {
            const VF *q = stack[top - 1].q, *pp = stack[top - 1].p;
            /* t = 2 (q.xyz x l); rotated = l + w t + q.xyz x t */
            VF tx = KFMA(q[1], l[2], -(q[2] * l[1]));
            VF ty = KFMA(q[2], l[0], -(q[0] * l[2]));
            VF tz = KFMA(q[0], l[1], -(q[1] * l[0]));
            tx = tx + tx; ty = ty + ty; tz = tz + tz;
            self->p[0] = pp[0] + KFMA(q[3], tx, l[0]) + KFMA(q[1], tz, -(q[2] * ty));
            self->p[1] = pp[1] + KFMA(q[3], ty, l[1]) + KFMA(q[2], tx, -(q[0] * tz));
            self->p[2] = pp[2] + KFMA(q[3], tz, l[2]) + KFMA(q[0], ty, -(q[1] * tx));
            /* Q = q · r */
            self->q[0] = KFMA(q[3], r[0], KFMA(q[0], r[3], KFMA(q[1], r[2], -(q[2] * r[1]))));
            self->q[1] = KFMA(q[3], r[1], KFMA(q[1], r[3], KFMA(q[2], r[0], -(q[0] * r[2]))));
            self->q[2] = KFMA(q[3], r[2], KFMA(q[2], r[3], KFMA(q[0], r[1], -(q[1] * r[0]))));
            self->q[3] = KFMA(q[3], r[3], -KFMA(q[0], r[0], KFMA(q[1], r[1], q[2] * r[2])));
        }
        /* 3. to the frames' rows, through the transposing tiles */
        for (int a = 0; a < 3; a++)
            KNAME(tile_push)(&tile_p, self->p[a], out_p);
        if (out_q)
            for (int a = 0; a < 4; a++)
                KNAME(tile_push)(&tile_q, self->q[a], out_q);
    }
    KNAME(tile_flush)(&tile_p, out_p);
    if (out_q)
        KNAME(tile_flush)(&tile_q, out_q);
    VI none = {0};
    int any = 0;
    for (int i = 0; i < KW; i++)
        any |= bad[i] != none[i];
    return any;
}

/* FK of `count` frames first, first + step, ... (a multiple of KW) into the
 * float32 outputs; a block with a lane out of range is redone by `slow`. */
static KTARGET void KNAME(frames)(const bvh_clip *clip, int first, int count, int step,
                                  float *positions, float *orientations)
{
    size_t joints = (size_t)clip->joint_count, channels = (size_t)clip->channel_count;
    float lanes[FK_F32_MAX_CHANNELS * KW];
    for (int k = 0; k + KW <= count; k += KW) {
        float *out_p[KW], *out_q[KW];
        const double *rows[KW];
        for (int i = 0; i < KW; i++) {
            rows[i] = clip->motion + ((size_t)first + (size_t)(k + i) * (size_t)step) * channels;
            out_p[i] = positions + (size_t)(k + i) * joints * 3;
            out_q[i] = orientations ? orientations + (size_t)(k + i) * joints * 4 : NULL;
        }
        KNAME(load_lanes)(rows, channels, lanes);
        if (KNAME(block)(clip, lanes, out_p, orientations ? out_q : NULL))
            fk_f32_scalar(clip, first + k * step, KW, step, out_p[0], out_q[0]);
    }
}

#undef VF
#undef VI
