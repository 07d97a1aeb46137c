/* bench_core.c - speed of the kinematics core against simple baselines.
 *
 * Usage: bench_core [--parse-only] [DIR | FILE.bvh ...]
 *
 * --parse-only measures the parse columns alone (warm, strtod, cold) and
 * prints FK as "-": a few seconds over the corpus instead of about 40, for
 * alternating A/B rounds of parser changes.
 *
 * For every .bvh file (a directory is scanned, files sorted by name) this
 * prints one row: parse throughput of bvh_parse (the full load, including
 * the Euler -> quaternion derivation) against a plain strtod reader of the
 * same text, and FK cost of fk_frames over the whole clip against a
 * baseline that rebuilds 3x3 rotation matrices from the raw Euler channel
 * values every frame. Every figure is the best (minimum time) of RUNS runs,
 * each run repeating the operation until it lasts at least TARGET_MS, and
 * every speed is also given as a ratio against its baseline measured in the
 * same process, which is what survives a noisy shared machine.
 *
 * Memory regimes. On a VM a page fault can cost microseconds, and a parse
 * writes about four times as many bytes as it reads (raw MOTION values plus
 * the derived rotations and translations), so whether the allocator hands
 * back recycled memory or fresh pages changes parse speed severalfold. glibc
 * also moves its mmap threshold as a process frees big blocks, which makes
 * figures depend on the order files are measured in. So the allocator is
 * pinned (glibc only) for each measurement:
 *   - warm: nothing is mmapped or trimmed, memory is recycled, no page
 *     faults: the CPU cost of the code (all columns but "cold");
 *   - cold: glibc's default 128 KiB thresholds pinned, so every large buffer
 *     is a fresh mapping faulted in on first write: what the first load of a
 *     clip in a fresh process pays ("cold MB/s").
 *
 * When no argument names a readable .bvh file (the shared corpus is absent),
 * a synthetic clip generated here in memory is measured instead, so
 * `make bench` always measures something.
 *
 * Exit status: 0, or 1 when a correctness cross-check fails (bvhd FK and the
 * baseline FK disagree, or a file the baseline reads fails to parse), since
 * a speed ratio against a baseline computing something else means nothing.
 * Being under the parse target is reported, not an error: on a shared noisy
 * machine that would make `make bench` flaky.
 */
#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include "core/bvh.h"
#include "core/error.h"
#include "core/fk.h"
#include "core/quat.h"

enum { RUNS = 5 };
static const double TARGET_MS = 50.0;          /* minimum length of one timed run */
static const double PARSE_GOAL_MB_S = 100.0;   /* the parse requirement */

/* Position agreement tolerance between bvhd FK and the baseline, relative to
 * the largest absolute coordinate of the clip (plus 1e-9 absolute). */
static const double FK_RELATIVE_TOLERANCE = 1e-9;

/* Results fold into this so no measured work can be optimised away. */
static volatile double benchmark_sink;

/* ======================================================================
 * timing
 * ====================================================================== */

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

typedef void (*bench_fn)(void *context);

static double time_calls_ns(bench_fn fn, void *context, long calls)
{
    double start = now_ns();
    for (long i = 0; i < calls; i++)
        fn(context);
    return now_ns() - start;
}

/* Best (minimum) time of one call of fn in nanoseconds: the call count per
 * run is calibrated by doubling until a run lasts about TARGET_MS, then RUNS
 * runs are timed and the fastest one is kept. */
static double best_ns_per_call(bench_fn fn, void *context)
{
    const double target_ns = TARGET_MS * 1e6;
    long calls = 1;
    double elapsed = time_calls_ns(fn, context, calls); /* also a warm-up */
    while (elapsed < target_ns / 8.0 && calls < (1L << 30)) {
        calls *= 2;
        elapsed = time_calls_ns(fn, context, calls);
    }
    if (elapsed < target_ns) {
        double scale = target_ns / (elapsed > 1.0 ? elapsed : 1.0);
        calls = (long)ceil((double)calls * scale * 1.05);
    }
    double best = INFINITY;
    for (int run = 0; run < RUNS; run++) {
        double per_call = time_calls_ns(fn, context, calls) / (double)calls;
        if (per_call < best)
            best = per_call;
    }
    return best;
}

/* ======================================================================
 * allocator regimes
 * ====================================================================== */

#ifdef __GLIBC__
static const int allocator_pinned = 1;
static void allocator_warm(void)
{
    mallopt(M_MMAP_MAX, 0);
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
}
static void allocator_cold(void)
{
    mallopt(M_MMAP_MAX, 65536);
    mallopt(M_MMAP_THRESHOLD, 128 * 1024);
    mallopt(M_TRIM_THRESHOLD, 128 * 1024);
}
#else
static const int allocator_pinned = 0;
static void allocator_warm(void) {}
static void allocator_cold(void) {}
#endif

/* Cost in nanoseconds of faulting in one fresh page (anonymous mapping,
 * first write), best of RUNS, or NaN when mmap fails. Context for the cold
 * column: it is a property of the machine, not of bvhd. */
static double page_fault_ns(void)
{
    long page = sysconf(_SC_PAGESIZE);
    if (page <= 0)
        page = 4096;
    const size_t pages = 1024;
    double best = INFINITY;
    for (int run = 0; run < RUNS; run++) {
        size_t bytes = pages * (size_t)page;
        char *memory = mmap(NULL, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS,
                            -1, 0);
        if (memory == MAP_FAILED)
            return NAN;
        double start = now_ns();
        for (size_t i = 0; i < bytes; i += (size_t)page)
            memory[i] = 1;
        double elapsed = now_ns() - start;
        benchmark_sink = benchmark_sink + memory[bytes - (size_t)page];
        munmap(memory, bytes);
        if (elapsed / (double)pages < best)
            best = elapsed / (double)pages;
    }
    return best;
}

/* ======================================================================
 * baseline parser: strtod over the MOTION numbers
 * ====================================================================== */

/* What a minimal reader extracts: channel count from a skim of the
 * HIERARCHY, then every MOTION value in file order. */
typedef struct {
    int joint_count;        /* ROOT and JOINT lines plus End Sites */
    int channel_count;      /* sum of CHANNELS counts */
    long declared_frames;
    double frame_time_s;
    size_t value_count;
    double *values;         /* owned */
} baseline_motion;

/* The reader needs a NUL-terminated text (strtod and strtol do). Returns 0,
 * or -1 when MOTION or its header is missing or memory runs out. Values are
 * read until strtod stops finding numbers. */
static int baseline_parse(const char *text, baseline_motion *out)
{
    memset(out, 0, sizeof *out);
    const char *p = text;
    /* hierarchy skim: words separated by blanks, only three of them matter */
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')
            p++;
        if (*p == '\0')
            return -1;
        const char *word = p;
        while (*p != '\0' && *p != ' ' && *p != '\t' && *p != '\r' && *p != '\n')
            p++;
        size_t length = (size_t)(p - word);
        if (length == 6 && memcmp(word, "MOTION", 6) == 0)
            break;
        if ((length == 4 && memcmp(word, "ROOT", 4) == 0) ||
            (length == 5 && memcmp(word, "JOINT", 5) == 0) ||
            (length == 3 && memcmp(word, "End", 3) == 0)) {
            out->joint_count++;
        } else if (length == 8 && memcmp(word, "CHANNELS", 8) == 0) {
            char *after;
            long count = strtol(p, &after, 10);
            if (after == p || count < 0 || count > 6)
                return -1;
            out->channel_count += (int)count;
            p = after;
        }
    }
    const char *frames = strstr(p, "Frames:");
    if (frames == NULL)
        return -1;
    char *after;
    out->declared_frames = strtol(frames + 7, &after, 10);
    const char *time_label = strstr(after, "Time:");
    if (time_label == NULL)
        return -1;
    out->frame_time_s = strtod(time_label + 5, &after);
    p = after;
    size_t capacity = out->declared_frames > 0 && out->channel_count > 0
        ? (size_t)out->declared_frames * (size_t)out->channel_count : 1024;
    out->values = malloc(capacity * sizeof *out->values);
    if (out->values == NULL)
        return -1;
    for (;;) {
        double v = strtod(p, &after);
        if (after == p)
            break;
        if (out->value_count == capacity) {
            double *grown = realloc(out->values, 2 * capacity * sizeof *grown);
            if (grown == NULL) {
                free(out->values);
                out->values = NULL;
                return -1;
            }
            out->values = grown;
            capacity *= 2;
        }
        out->values[out->value_count++] = v;
        p = after;
    }
    return 0;
}

/* ======================================================================
 * baseline FK: Euler channels -> 3x3 matrices, every frame
 * ====================================================================== */

/* dst = a·b for row-major 3x3 matrices; dst may alias a or b. */
static void matrix3_mul(double dst[9], const double a[9], const double b[9])
{
    double m[9];
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            m[r * 3 + c] = a[r * 3 + 0] * b[0 * 3 + c] + a[r * 3 + 1] * b[1 * 3 + c] +
                           a[r * 3 + 2] * b[2 * 3 + c];
    memcpy(dst, m, sizeof m);
}

/* Rotation of angle_rad about axis 0 (X), 1 (Y) or 2 (Z), acting on column
 * vectors, row-major. */
static void matrix3_axis(double m[9], int axis, double angle_rad)
{
    double c = cos(angle_rad), s = sin(angle_rad);
    static const double identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    memcpy(m, identity, sizeof identity);
    int i = (axis + 1) % 3, k = (axis + 2) % 3; /* the plane the axis turns */
    m[i * 3 + i] = c;
    m[i * 3 + k] = -s;
    m[k * 3 + i] = s;
    m[k * 3 + k] = c;
}

/* World positions of every joint of every frame, computed straight from the
 * MOTION rows: local R = product of the channel rotations in listed order,
 * local translation = OFFSET with position channels written over it, then
 * G_i = G_parent·R_i and P_i = P_parent + G_parent·L_i. `globals` is
 * scratch of joint_count·9 doubles; positions get frame_count·joint_count·3. */
static void baseline_fk(const bvh_clip *clip, double *positions, double *globals)
{
    const int joint_count = clip->joint_count;
    for (int f = 0; f < clip->frame_count; f++) {
        const double *row = clip->motion + (size_t)f * (size_t)clip->channel_count;
        double *frame_positions = positions + (size_t)f * (size_t)joint_count * 3;
        for (int j = 0; j < joint_count; j++) {
            const bvh_joint *joint = &clip->joints[j];
            double local[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
            double translation[3] = {joint->offset[0], joint->offset[1], joint->offset[2]};
            const double *values = row + joint->channel_base;
            for (int c = 0; c < joint->channel_count; c++) {
                int channel = joint->channels[c];
                if (channel < 3) {
                    translation[channel] = values[c];
                } else {
                    double axis_rotation[9];
                    matrix3_axis(axis_rotation, channel - 3, values[c] * BVHD_DEG_TO_RAD);
                    matrix3_mul(local, local, axis_rotation);
                }
            }
            double *g = globals + 9 * j;
            double *p = frame_positions + 3 * j;
            if (joint->parent < 0) {
                memcpy(g, local, sizeof local);
                memcpy(p, translation, sizeof translation);
            } else {
                const double *gp = globals + 9 * joint->parent;
                const double *pp = frame_positions + 3 * joint->parent;
                for (int r = 0; r < 3; r++)
                    p[r] = pp[r] + gp[r * 3 + 0] * translation[0] +
                           gp[r * 3 + 1] * translation[1] + gp[r * 3 + 2] * translation[2];
                matrix3_mul(g, gp, local);
            }
        }
    }
}

/* ======================================================================
 * the measured jobs
 * ====================================================================== */

typedef struct {
    const char *text;
    size_t length;
} parse_job;

static void run_bvh_parse(void *context)
{
    const parse_job *job = context;
    bvh_clip *clip;
    if (bvh_parse(job->text, job->length, NULL, &clip, NULL) != 0) {
        benchmark_sink = benchmark_sink + 1.0;
        return;
    }
    benchmark_sink = benchmark_sink + (double)clip->frame_count +
                     (clip->frame_count ? clip->motion[0] : 0.0);
    bvh_clip_free(clip);
}

static void run_baseline_parse(void *context)
{
    const parse_job *job = context;
    baseline_motion motion;
    if (baseline_parse(job->text, &motion) != 0) {
        benchmark_sink = benchmark_sink + 1.0;
        return;
    }
    benchmark_sink = benchmark_sink + (double)motion.value_count +
                     (motion.value_count ? motion.values[motion.value_count - 1] : 0.0);
    free(motion.values);
}

typedef struct {
    bvh_clip *clip;
} derive_job;

static void run_derive(void *context)
{
    derive_job *job = context;
    if (bvh_clip_derive(job->clip, NULL) != 0)
        benchmark_sink = benchmark_sink + 1.0;
}

typedef struct {
    const bvh_clip *clip;
    double *positions;      /* frame_count·joint_count·3 */
    double *orientations;   /* frame_count·joint_count·4 (bvhd only) */
    double *globals;        /* joint_count·9 (baseline only) */
} fk_job;

static void run_fk_frames(void *context)
{
    fk_job *job = context;
    int written = fk_frames(job->clip, 0, job->clip->frame_count, 1, job->positions,
                            job->orientations);
    benchmark_sink = benchmark_sink + (double)written + job->positions[0];
}

/* The float32 whole-clip path (fk_frames_f32): with orientations, and
 * positions only (what `bvhd fk --format f32` runs). */
typedef struct {
    const bvh_clip *clip;
    float *positions;    /* frame_count·joint_count·3 */
    float *orientations; /* frame_count·joint_count·4, or NULL */
} fk_f32_job;

static void run_fk_frames_f32(void *context)
{
    fk_f32_job *job = context;
    int written = fk_frames_f32(job->clip, 0, job->clip->frame_count, 1, job->positions,
                                job->orientations);
    benchmark_sink = benchmark_sink + (double)written + job->positions[0];
}

static void run_baseline_fk(void *context)
{
    fk_job *job = context;
    baseline_fk(job->clip, job->positions, job->globals);
    benchmark_sink = benchmark_sink + job->positions[0];
}

/* ======================================================================
 * inputs: files, or a synthetic clip
 * ====================================================================== */

typedef struct {
    char name[64];
    char *text;     /* owned, NUL-terminated (the baseline reader needs it) */
    size_t length;  /* bytes, without the NUL */
} input_text;

/* Read a whole file. Returns 0 or -1 with a message on stderr. */
static int read_file(const char *path, const char *name, input_text *out)
{
    FILE *file = fopen(path, "rb");
    if (file == NULL) {
        fprintf(stderr, "bench_core: %s: %s\n", path, strerror(errno));
        return -1;
    }
    int rc = -1;
    long size = -1;
    if (fseek(file, 0, SEEK_END) == 0)
        size = ftell(file);
    if (size < 0 || fseek(file, 0, SEEK_SET) != 0) {
        fprintf(stderr, "bench_core: %s: cannot find its size\n", path);
        goto done;
    }
    out->text = malloc((size_t)size + 1);
    if (out->text == NULL) {
        fprintf(stderr, "bench_core: %s: out of memory\n", path);
        goto done;
    }
    if (fread(out->text, 1, (size_t)size, file) != (size_t)size) {
        fprintf(stderr, "bench_core: %s: short read\n", path);
        free(out->text);
        out->text = NULL;
        goto done;
    }
    out->text[size] = '\0';
    out->length = (size_t)size;
    snprintf(out->name, sizeof out->name, "%s", name);
    rc = 0;
done:
    fclose(file);
    return rc;
}

static int has_bvh_suffix(const char *name)
{
    size_t n = strlen(name);
    return n > 4 && strcmp(name + n - 4, ".bvh") == 0;
}

static int compare_names(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* Append the .bvh files of a directory, sorted by name, to inputs. Returns
 * how many were added, or -1 when the directory cannot be opened. */
static int load_directory(const char *dir_path, input_text **inputs, int *input_count)
{
    DIR *dir = opendir(dir_path);
    if (dir == NULL)
        return -1;
    char **names = NULL;
    int name_count = 0;
    struct dirent *entry;
    while ((entry = readdir(dir)) != NULL) {
        if (!has_bvh_suffix(entry->d_name))
            continue;
        char **grown = realloc(names, (size_t)(name_count + 1) * sizeof *grown);
        char *copy = strdup(entry->d_name);
        if (grown == NULL || copy == NULL) {
            fprintf(stderr, "bench_core: out of memory\n");
            exit(1);
        }
        names = grown;
        names[name_count++] = copy;
    }
    closedir(dir);
    qsort(names, (size_t)name_count, sizeof *names, compare_names);
    int added = 0;
    for (int i = 0; i < name_count; i++) {
        char path[4096];
        snprintf(path, sizeof path, "%s/%s", dir_path, names[i]);
        input_text *grown = realloc(*inputs, (size_t)(*input_count + 1) * sizeof *grown);
        if (grown == NULL) {
            fprintf(stderr, "bench_core: out of memory\n");
            exit(1);
        }
        *inputs = grown;
        if (read_file(path, names[i], &(*inputs)[*input_count]) == 0) {
            (*input_count)++;
            added++;
        }
        free(names[i]);
    }
    free(names);
    return added;
}

/* A growable text buffer for the synthetic clip. */
typedef struct {
    char *data;
    size_t length, capacity;
} text_buffer;

static void text_append(text_buffer *buffer, const char *format, ...)
    __attribute__((format(printf, 2, 3)));

static void text_append(text_buffer *buffer, const char *format, ...)
{
    for (;;) {
        size_t room = buffer->capacity - buffer->length;
        va_list args;
        va_start(args, format);
        int n = vsnprintf(buffer->data ? buffer->data + buffer->length : NULL, room, format, args);
        va_end(args);
        if (n < 0) {
            fprintf(stderr, "bench_core: formatting failed\n");
            exit(1);
        }
        if ((size_t)n < room) {
            buffer->length += (size_t)n;
            return;
        }
        size_t capacity = buffer->capacity ? buffer->capacity * 2 : 1 << 16;
        while (capacity - buffer->length <= (size_t)n)
            capacity *= 2;
        char *grown = realloc(buffer->data, capacity);
        if (grown == NULL) {
            fprintf(stderr, "bench_core: out of memory\n");
            exit(1);
        }
        buffer->data = grown;
        buffer->capacity = capacity;
    }
}

enum {
    SYNTH_LIMBS = 5,          /* chains hanging off the root */
    SYNTH_CHAIN = 5,          /* joints per chain, each ending in an End Site */
    SYNTH_FRAMES = 2400,      /* 20 s at 120 fps */
};

/* A BVH text shaped like real captures: a 6-channel root (position then
 * ZXY rotation), SYNTH_LIMBS chains of SYNTH_CHAIN 3-channel joints with End
 * Sites, tab indentation, CRLF-free, values with six decimals. */
static void make_synthetic(input_text *out)
{
    text_buffer text = {0};
    text_append(&text, "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0.000000 90.000000 0.000000\n"
                       "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
    int channels = 6;
    for (int limb = 0; limb < SYNTH_LIMBS; limb++) {
        for (int k = 0; k < SYNTH_CHAIN; k++) {
            int depth = k + 1;
            text_append(&text, "%*sJOINT Limb%d_%d\n%*s{\n", depth, "", limb, k, depth, "");
            double angle = 2.0 * BVHD_PI * limb / SYNTH_LIMBS;
            text_append(&text, "%*s\tOFFSET %.6f %.6f %.6f\n", depth, "",
                        k == 0 ? 10.0 * cos(angle) : 0.0, k == 0 ? 0.0 : 12.5 - k,
                        k == 0 ? 10.0 * sin(angle) : 1.5);
            text_append(&text, "%*s\tCHANNELS 3 Zrotation Xrotation Yrotation\n", depth, "");
            channels += 3;
        }
        int depth = SYNTH_CHAIN + 1;
        text_append(&text, "%*sEnd Site\n%*s{\n%*s\tOFFSET 0.000000 5.000000 0.000000\n%*s}\n",
                    depth, "", depth, "", depth, "", depth, "");
        for (int k = SYNTH_CHAIN - 1; k >= 0; k--)
            text_append(&text, "%*s}\n", k + 1, "");
    }
    text_append(&text, "}\nMOTION\nFrames: %d\nFrame Time: 0.008333\n", SYNTH_FRAMES);
    for (int f = 0; f < SYNTH_FRAMES; f++) {
        double t = f / 120.0;
        for (int c = 0; c < channels; c++) {
            double value = c < 3 ? 50.0 * sin(0.7 * t + c) + (c == 1 ? 90.0 : 0.0)
                                 : 40.0 * sin(1.3 * t + 0.37 * c) + 5.0 * cos(7.1 * t + c);
            text_append(&text, c + 1 < channels ? "%.6f " : "%.6f\n", value);
        }
    }
    out->text = text.data;
    out->length = text.length;
    snprintf(out->name, sizeof out->name, "synthetic-%dj-%df",
             1 + SYNTH_LIMBS * (SYNTH_CHAIN + 1), SYNTH_FRAMES);
}

/* ======================================================================
 * one clip
 * ====================================================================== */

typedef struct {
    double bytes;
    double parse_ns, baseline_parse_ns, cold_parse_ns;
    double joint_frames;           /* frame_count · joint_count */
    double fk_ns, baseline_fk_ns;
    double f32_ns, f32_positions_ns; /* fk_frames_f32 with / without orientations */
    int failed;                    /* a correctness check failed */
    int measured_fk;
} clip_result;

/* "12.3M"-style rendering of a rate. */
static const char *format_rate(char buffer[16], double per_second)
{
    if (per_second >= 1e6)
        snprintf(buffer, 16, "%.2fM", per_second / 1e6);
    else if (per_second >= 1e3)
        snprintf(buffer, 16, "%.1fk", per_second / 1e3);
    else
        snprintf(buffer, 16, "%.0f", per_second);
    return buffer;
}

static const char *TABLE_HEADER =
    "file                                          KiB joints frames |"
    " parse MB/s  strtod MB/s  ratio derive%  cold MB/s |"
    " FK ns/jnt  base ns/jnt   ratio    FK fps |"
    " f32 ns/jnt  ratio f32pos ns/jnt  ratio  f32 |dP| |"
    "  max |dP|    checksum\n";

/* Set by --parse-only: skip the FK columns. */
static int parse_only;

/* Measure one text and print its row. */
static clip_result bench_clip(const input_text *input)
{
    clip_result result = {.bytes = (double)input->length};
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    if (bvh_parse(input->text, input->length, NULL, &clip, &err) != 0) {
        baseline_motion motion;
        int baseline_ok = baseline_parse(input->text, &motion) == 0;
        if (baseline_ok)
            free(motion.values);
        printf("%-42s %7.1f  bvh_parse refused it: line %d: %s (%s)\n", input->name,
               input->length / 1024.0, err.line, err.message, bvhd_code_name(err.code));
        result.failed = baseline_ok;
        result.bytes = 0.0;
        return result;
    }

    parse_job pj = {input->text, input->length};
    allocator_cold();
    result.cold_parse_ns = best_ns_per_call(run_bvh_parse, &pj);
    allocator_warm();
    result.parse_ns = best_ns_per_call(run_bvh_parse, &pj);
    result.baseline_parse_ns = best_ns_per_call(run_baseline_parse, &pj);
    derive_job dj = {clip};
    double derive_ns = best_ns_per_call(run_derive, &dj);

    /* the baseline reader must see the same numbers */
    baseline_motion motion;
    size_t value_mismatches = 0;
    size_t loaded_values = (size_t)clip->frame_count * (size_t)clip->channel_count;
    if (baseline_parse(input->text, &motion) != 0 || motion.value_count < loaded_values) {
        printf("  note: the strtod baseline read fewer values than bvh_parse\n");
        value_mismatches = loaded_values;
    } else {
        for (size_t i = 0; i < loaded_values; i++)
            if (motion.values[i] != clip->motion[i])
                value_mismatches++;
    }
    free(motion.values);

    size_t entries = (size_t)clip->frame_count * (size_t)clip->joint_count;
    result.joint_frames = (double)entries;
    double *positions = malloc((entries ? entries : 1) * 3 * sizeof *positions);
    double *base_positions = malloc((entries ? entries : 1) * 3 * sizeof *base_positions);
    double *orientations = malloc((entries ? entries : 1) * 4 * sizeof *orientations);
    double *globals = malloc((size_t)clip->joint_count * 9 * sizeof *globals);
    float *f32_positions = malloc((entries ? entries : 1) * 3 * sizeof *f32_positions);
    float *f32_orientations = malloc((entries ? entries : 1) * 4 * sizeof *f32_orientations);
    if (!positions || !base_positions || !orientations || !globals || !f32_positions ||
        !f32_orientations) {
        fprintf(stderr, "bench_core: out of memory\n");
        exit(1);
    }

    fk_job bvhd_fk = {clip, positions, orientations, NULL};
    fk_job base_fk = {clip, base_positions, NULL, globals};
    double max_difference = 0.0, max_coordinate = 0.0, checksum = 0.0, f32_difference = 0.0;
    if (entries > 0 && !parse_only) {
        result.measured_fk = 1;
        result.fk_ns = best_ns_per_call(run_fk_frames, &bvhd_fk);
        result.baseline_fk_ns = best_ns_per_call(run_baseline_fk, &base_fk);
        fk_f32_job f32_fk = {clip, f32_positions, f32_orientations};
        fk_f32_job f32_pos = {clip, f32_positions, NULL};
        result.f32_ns = best_ns_per_call(run_fk_frames_f32, &f32_fk);
        result.f32_positions_ns = best_ns_per_call(run_fk_frames_f32, &f32_pos);
        /* both buffers hold the last run's output */
        for (size_t i = 0; i < entries * 3; i++) {
            double d = fabs(positions[i] - base_positions[i]);
            if (d > max_difference || isnan(d))
                max_difference = isnan(d) ? INFINITY : d;
            if (fabs(positions[i]) > max_coordinate)
                max_coordinate = fabs(positions[i]);
            checksum += positions[i];
        }
        for (size_t i = 0; i < entries * 4; i++)
            checksum += orientations[i];
        for (size_t i = 0; i < entries * 3; i++) {
            double d = fabs(f32_positions[i] - base_positions[i]);
            if (d > f32_difference || isnan(d))
                f32_difference = isnan(d) ? INFINITY : d;
        }
    }
    int fk_agrees = max_difference <= FK_RELATIVE_TOLERANCE * max_coordinate + 1e-9;

    char fps[16];
    double parse_mb_s = result.bytes / result.parse_ns * 1e3;
    double base_mb_s = result.bytes / result.baseline_parse_ns * 1e3;
    double cold_mb_s = result.bytes / result.cold_parse_ns * 1e3;
    printf("%-42s %7.1f %6d %6d | %9.1f%s %12.1f %5.2fx %6.1f%% %9.1f%s |",
           input->name, input->length / 1024.0, clip->joint_count, clip->frame_count,
           parse_mb_s, parse_mb_s < PARSE_GOAL_MB_S ? "<" : " ", base_mb_s,
           result.baseline_parse_ns / result.parse_ns, 100.0 * derive_ns / result.parse_ns,
           cold_mb_s, cold_mb_s < PARSE_GOAL_MB_S ? "<" : " ");
    if (result.measured_fk) {
        double fk_per_joint = result.fk_ns / (double)entries;
        double base_per_joint = result.baseline_fk_ns / (double)entries;
        printf(" %9.2f %12.2f %6.2fx %9s | %10.2f %5.2fx %13.2f %5.2fx %9.2e | %9.2e %s %.9e\n",
               fk_per_joint, base_per_joint, base_per_joint / fk_per_joint,
               format_rate(fps, clip->frame_count / (result.fk_ns * 1e-9)),
               result.f32_ns / (double)entries, result.baseline_fk_ns / result.f32_ns,
               result.f32_positions_ns / (double)entries,
               result.baseline_fk_ns / result.f32_positions_ns, f32_difference,
               max_difference, fk_agrees ? "ok" : "!!", checksum);
    } else {
        printf(" %9s %12s %7s %9s | %10s %6s %13s %6s %9s | %s\n", "-", "-", "-", "-", "-",
               "-", "-", "-", "-", parse_only ? "(--parse-only)" : "(no frames)");
    }
    if (value_mismatches)
        printf("  note: %zu of %zu MOTION values differ between number_parse and strtod\n",
               value_mismatches, loaded_values);
    if (!fk_agrees) {
        printf("  FK CHECK FAILED: bvhd and baseline positions differ by %.3e "
               "(largest coordinate %.3e)\n", max_difference, max_coordinate);
        result.failed = 1;
    }
    for (int i = 0; i < clip->warning_count; i++)
        printf("  warning: %s\n", clip->warnings[i]);
    fflush(stdout);

    free(positions);
    free(base_positions);
    free(orientations);
    free(globals);
    free(f32_positions);
    free(f32_orientations);
    bvh_clip_free(clip);
    return result;
}

/* ======================================================================
 * main
 * ====================================================================== */

int main(int argc, char **argv)
{
    input_text *inputs = NULL;
    int input_count = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--parse-only") == 0) {
            parse_only = 1;
            continue;
        }
        struct stat st;
        if (stat(argv[i], &st) != 0) {
            printf("bench_core: %s not found\n", argv[i]);
            continue;
        }
        if (S_ISDIR(st.st_mode)) {
            int added = load_directory(argv[i], &inputs, &input_count);
            if (added <= 0)
                printf("bench_core: no readable .bvh file in %s\n", argv[i]);
        } else {
            input_text *grown = realloc(inputs, (size_t)(input_count + 1) * sizeof *grown);
            if (grown == NULL)
                return 1;
            inputs = grown;
            const char *slash = strrchr(argv[i], '/');
            if (read_file(argv[i], slash ? slash + 1 : argv[i], &inputs[input_count]) == 0)
                input_count++;
        }
    }
    if (input_count == 0) {
        printf("bench_core: no shared BVH corpus (set BVHD_SHARED_BVH or pass a directory); "
               "measuring a synthetic clip generated in memory\n");
        inputs = malloc(sizeof *inputs);
        if (inputs == NULL)
            return 1;
        make_synthetic(&inputs[0]);
        input_count = 1;
    }

    printf("bench_core: best of %d runs, each >= %.0f ms; MB = 10^6 bytes; ratio = "
           "baseline time / bvhd time (> 1: bvhd faster)\n", RUNS, TARGET_MS);
    printf("  parse: bvh_parse (full load incl. Euler->quaternion derivation) vs a strtod "
           "reader; derive%% = share of the parse spent in bvh_clip_derive\n");
    printf("  FK: fk_frames over the whole clip vs Euler->3x3 matrices rebuilt every frame; "
           "'<' marks a parse under %.0f MB/s\n", PARSE_GOAL_MB_S);
    printf("  memory: all columns warm (allocator recycles memory) except 'cold MB/s' (fresh "
           "pages each parse)%s; page fault here: %.2f us per page\n\n",
           allocator_pinned ? "" : " [allocator NOT pinned: not glibc]", page_fault_ns() * 1e-3);
    printf("%s", TABLE_HEADER);

    double total_bytes = 0, total_parse_ns = 0, total_base_parse_ns = 0, total_cold_ns = 0;
    double total_joint_frames = 0, total_fk_ns = 0, total_base_fk_ns = 0;
    double total_f32_ns = 0, total_f32_positions_ns = 0;
    int parsed_files = 0, warm_below = 0, cold_below = 0;
    double worst_mb_s = INFINITY, worst_cold_mb_s = INFINITY;
    char worst_name[64] = "", worst_cold_name[64] = "";
    int failures = 0;
    double wall_start = now_ns();
    for (int i = 0; i < input_count; i++) {
        clip_result r = bench_clip(&inputs[i]);
        failures += r.failed;
        if (r.bytes > 0) {
            parsed_files++;
            total_bytes += r.bytes;
            total_parse_ns += r.parse_ns;
            total_base_parse_ns += r.baseline_parse_ns;
            total_cold_ns += r.cold_parse_ns;
            double mb_s = r.bytes / r.parse_ns * 1e3;
            double cold_mb_s = r.bytes / r.cold_parse_ns * 1e3;
            warm_below += mb_s < PARSE_GOAL_MB_S;
            cold_below += cold_mb_s < PARSE_GOAL_MB_S;
            if (mb_s < worst_mb_s) {
                worst_mb_s = mb_s;
                snprintf(worst_name, sizeof worst_name, "%s", inputs[i].name);
            }
            if (cold_mb_s < worst_cold_mb_s) {
                worst_cold_mb_s = cold_mb_s;
                snprintf(worst_cold_name, sizeof worst_cold_name, "%s", inputs[i].name);
            }
        }
        if (r.measured_fk) {
            total_joint_frames += r.joint_frames;
            total_fk_ns += r.fk_ns;
            total_base_fk_ns += r.baseline_fk_ns;
            total_f32_ns += r.f32_ns;
            total_f32_positions_ns += r.f32_positions_ns;
        }
        free(inputs[i].text);
    }
    free(inputs);

    printf("\n");
    if (total_bytes > 0) {
        /* totals: bytes of all files over the time to parse each once */
        double mb_s = total_bytes / total_parse_ns * 1e3;
        double cold_mb_s = total_bytes / total_cold_ns * 1e3;
        printf("total parse, warm: %.2f MB in %d files: bvh_parse %.1f MB/s, strtod baseline "
               "%.1f MB/s, ratio %.2fx; slowest file %.1f MB/s (%s)\n",
               total_bytes / 1e6, parsed_files, mb_s, total_bytes / total_base_parse_ns * 1e3,
               total_base_parse_ns / total_parse_ns, worst_mb_s, worst_name);
        printf("total parse, cold: bvh_parse %.1f MB/s (%.2fx of warm); slowest file %.1f MB/s "
               "(%s)\n", cold_mb_s, cold_mb_s / mb_s, worst_cold_mb_s, worst_cold_name);
        printf("parse target %.0f MB/s: warm %s (%d of %d files below), cold %s (%d of %d files "
               "below)\n", PARSE_GOAL_MB_S, mb_s >= PARSE_GOAL_MB_S ? "PASS" : "BELOW TARGET",
               warm_below, parsed_files, cold_mb_s >= PARSE_GOAL_MB_S ? "PASS" : "BELOW TARGET",
               cold_below, parsed_files);
    }
    if (total_joint_frames > 0)
        printf("total FK: %.0f joint-frames: fk_frames %.2f ns/joint, baseline %.2f ns/joint, "
               "ratio %.2fx\n", total_joint_frames, total_fk_ns / total_joint_frames,
               total_base_fk_ns / total_joint_frames, total_base_fk_ns / total_fk_ns);
    if (total_joint_frames > 0)
        printf("total FK float32 (%s): with orientations %.2f ns/joint (%.0f M/s, ratio %.2fx), "
               "positions only %.2f ns/joint (%.0f M/s, ratio %.2fx)\n",
               fk_path_name(fk_path_auto_f32()), total_f32_ns / total_joint_frames,
               total_joint_frames / total_f32_ns * 1e3, total_base_fk_ns / total_f32_ns,
               total_f32_positions_ns / total_joint_frames,
               total_joint_frames / total_f32_positions_ns * 1e3,
               total_base_fk_ns / total_f32_positions_ns);
    /* one machine-readable line for bench/bench_summary.mjs (bench/README.md) */
    printf("SUMMARY core files=%d bytes=%.0f parse_warm_mb_s=%.3f parse_cold_mb_s=%.3f "
           "strtod_mb_s=%.3f joint_frames=%.0f fk_ns_per_joint=%.4f base_fk_ns_per_joint=%.4f "
           "fk_f32_ns_per_joint=%.4f fk_f32_pos_ns_per_joint=%.4f checks=%s\n",
           parsed_files, total_bytes,
           total_bytes > 0 ? total_bytes / total_parse_ns * 1e3 : 0.0,
           total_bytes > 0 ? total_bytes / total_cold_ns * 1e3 : 0.0,
           total_bytes > 0 ? total_bytes / total_base_parse_ns * 1e3 : 0.0, total_joint_frames,
           total_joint_frames > 0 ? total_fk_ns / total_joint_frames : 0.0,
           total_joint_frames > 0 ? total_base_fk_ns / total_joint_frames : 0.0,
           total_joint_frames > 0 ? total_f32_ns / total_joint_frames : 0.0,
           total_joint_frames > 0 ? total_f32_positions_ns / total_joint_frames : 0.0,
           failures ? "failed" : "ok");
    printf("bench_core: %.1f s; correctness checks: %s\n", (now_ns() - wall_start) * 1e-9,
           failures ? "FAILED" : "ok");
    return failures ? 1 : 0;
}
