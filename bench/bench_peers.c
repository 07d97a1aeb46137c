/* bench_peers.c - bvhd's side of two comparisons of bench/bench_summary.mjs.
 *
 *   bench_peers dump CLIP.bvh OUT    FK of every frame (fk_frames), positions as
 *                                    float64 into OUT for the numpy/scipy oracle
 *                                    (bench/peer_numpy.py check); OUT holds the
 *                                    8 bytes "BVHDPOS1", int32 joint count,
 *                                    int32 frame count (little-endian), then
 *                                    frames x joints x 3 doubles
 *   bench_peers ccd TARGETS.json     CCD through the public core IK API
 *                                    (ik_chain_new + ik_solve) on the arm and the
 *                                    targets of TARGETS.json (bench/ccd_targets.mjs),
 *                                    as bench/peer_three.mjs ccd does with three.js
 *
 * ccd prints one line `RESULT bvhd_ccd targets=N us_median=U success=S`: U is the
 * median over the targets of the time of one warm solve (each target solved
 * `repeats` times from the straight rest pose, the time divided by repeats, after
 * one untimed pass over every target), S the share of targets whose end ends
 * within the tolerance, in percent. Exit status 1 on a setup error.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/bvh.h"
#include "core/fk.h"
#include "core/ik.h"

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
}

/* The whole file, NUL-terminated; NULL on failure. */
static char *read_text(const char *path, size_t *length_out)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL)
        return NULL;
    char *text = NULL;
    if (fseek(f, 0, SEEK_END) == 0) {
        long size = ftell(f);
        if (size >= 0 && fseek(f, 0, SEEK_SET) == 0 && (text = malloc((size_t)size + 1))) {
            if (fread(text, 1, (size_t)size, f) != (size_t)size) {
                free(text);
                text = NULL;
            } else {
                text[size] = '\0';
                *length_out = (size_t)size;
            }
        }
    }
    fclose(f);
    return text;
}

static bvh_clip *parse_or_report(const char *what, const char *text, size_t length)
{
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    if (bvh_parse(text, length, NULL, &clip, &err)) {
        fprintf(stderr, "bench_peers: %s: line %d: %s\n", what, err.line, err.message);
        return NULL;
    }
    return clip;
}

/* ---- dump ------------------------------------------------------------------ */

static void put_le32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (unsigned char)(v >> (8 * i));
}

static int dump(const char *clip_path, const char *out_path)
{
    size_t length;
    char *text = read_text(clip_path, &length);
    if (text == NULL) {
        fprintf(stderr, "bench_peers: cannot read %s\n", clip_path);
        return 1;
    }
    bvh_clip *clip = parse_or_report(clip_path, text, length);
    free(text);
    if (clip == NULL)
        return 1;
    size_t values = (size_t)clip->frame_count * (size_t)clip->joint_count * 3;
    double *positions = malloc((values ? values : 1) * sizeof *positions);
    double *orientations = malloc((values ? values / 3 * 4 : 1) * sizeof *orientations);
    FILE *out = fopen(out_path, "wb");
    int rc = 1;
    if (positions && orientations && out &&
        fk_frames(clip, 0, clip->frame_count, 1, positions, orientations) == clip->frame_count) {
        unsigned char header[16];
        memcpy(header, "BVHDPOS1", 8);
        put_le32(header + 8, (uint32_t)clip->joint_count);
        put_le32(header + 12, (uint32_t)clip->frame_count);
        /* the doubles are written in host order: the machines here are little-endian */
        rc = fwrite(header, 1, sizeof header, out) != sizeof header ||
             fwrite(positions, sizeof *positions, values, out) != values;
    }
    if (out && fclose(out))
        rc = 1;
    if (rc)
        fprintf(stderr, "bench_peers: dump of %s to %s failed\n", clip_path, out_path);
    free(positions);
    free(orientations);
    bvh_clip_free(clip);
    return rc;
}

/* ---- ccd ------------------------------------------------------------------- */

/* The number after "key": in a flat JSON text; -1 when absent. */
static int json_number(const char *text, const char *key, double *value)
{
    char quoted[64];
    snprintf(quoted, sizeof quoted, "\"%s\"", key);
    const char *at = strstr(text, quoted);
    if (at == NULL || (at = strchr(at + strlen(quoted), ':')) == NULL)
        return -1;
    char *end;
    *value = strtod(at + 1, &end);
    return end == at + 1 ? -1 : 0;
}

/* The arm as a BVH clip: J0 (6 channels) .. J{links-1} (3 channels) and an End
 * Site, each link_length up +Y; one frame of zeros, the straight rest pose. */
static bvh_clip *arm_clip(int links, double link_length)
{
    size_t capacity = 512 + (size_t)links * 160;
    char *text = malloc(capacity);
    if (text == NULL)
        return NULL;
    size_t n = 0;
    n += (size_t)snprintf(text + n, capacity - n, "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\n"
                          "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
    for (int j = 1; j < links; j++)
        n += (size_t)snprintf(text + n, capacity - n,
                              "JOINT J%d\n{\nOFFSET 0 %.17g 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n",
                              j, link_length);
    n += (size_t)snprintf(text + n, capacity - n, "End Site\n{\nOFFSET 0 %.17g 0\n}\n", link_length);
    for (int j = 0; j < links; j++)
        n += (size_t)snprintf(text + n, capacity - n, "}\n");
    n += (size_t)snprintf(text + n, capacity - n, "MOTION\nFrames: 1\nFrame Time: 0.1\n");
    for (int c = 0; c < 6 + 3 * (links - 1); c++)
        n += (size_t)snprintf(text + n, capacity - n, "0 ");
    n += (size_t)snprintf(text + n, capacity - n, "\n");
    bvh_clip *clip = parse_or_report("the arm", text, n);
    free(text);
    return clip;
}

static int compare_doubles(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static int ccd(const char *targets_path)
{
    size_t length;
    char *text = read_text(targets_path, &length);
    if (text == NULL) {
        fprintf(stderr, "bench_peers: cannot read %s\n", targets_path);
        return 1;
    }
    double links_d, link_length, iterations_d, tolerance, repeats_d, count_d;
    const char *list = strstr(text, "\"targets\"");
    if (json_number(text, "links", &links_d) || json_number(text, "link_length", &link_length) ||
        json_number(text, "iterations", &iterations_d) || json_number(text, "tolerance", &tolerance) ||
        json_number(text, "repeats", &repeats_d) || json_number(text, "count", &count_d) ||
        list == NULL || !(links_d >= 1 && links_d <= 32) || !(count_d >= 1 && count_d <= 1e6) ||
        !(repeats_d >= 1 && repeats_d <= 1e6)) {
        fprintf(stderr, "bench_peers: %s is not a targets file of bench/ccd_targets.mjs\n",
                targets_path);
        free(text);
        return 1;
    }
    int links = (int)links_d, count = (int)count_d, repeats = (int)repeats_d;
    double *targets = malloc((size_t)count * 3 * sizeof *targets);
    double *per_solve_us = malloc((size_t)count * sizeof *per_solve_us);
    const char *at = list + strlen("\"targets\"");
    int read = 0;
    while (targets && read < 3 * count && *at) {
        if (strchr("-+0123456789.", *at)) {
            char *end;
            targets[read++] = strtod(at, &end);
            at = end;
        } else {
            at++;
        }
    }
    free(text);
    bvh_clip *clip = arm_clip(links, link_length);
    ik_chain *chain = NULL;
    bvhd_error err = {0};
    int rc = 1;
    if (read != 3 * count || per_solve_us == NULL || clip == NULL ||
        ik_chain_new(clip, 0, clip->joint_count - 1, &chain, &err)) {
        fprintf(stderr, "bench_peers: cannot set up the CCD arm (%d of %d coordinates read) %s\n",
                read, 3 * count, err.message);
        goto done;
    }
    size_t joints = (size_t)clip->joint_count;
    double out[33 * 7]; /* links <= 32: at most 33 joints */
    double start[33 * 7]; /* frame 0's local pose: the straight arm */
    bvh_clip_frame_pose(clip, 0, start, start + joints * 4);
    ik_options options = {.solver = IK_CCD, .max_iterations = (int)iterations_d,
                          .tolerance = tolerance};
    int reached = 0;
    for (int i = 0; i < count; i++) { /* the success count, and the warm-up pass */
        ik_result result = {0};
        if (ik_solve(chain, &options, start, start + joints * 4,
                     targets + 3 * i, out, out + joints * 4, &result, &err)) {
            fprintf(stderr, "bench_peers: ik_solve: %s\n", err.message);
            goto done;
        }
        reached += result.error <= tolerance;
    }
    for (int i = 0; i < count; i++) {
        double t0 = now_ns();
        for (int k = 0; k < repeats; k++) {
            ik_result result = {0};
            ik_solve(chain, &options, start, start + joints * 4,
                     targets + 3 * i, out, out + joints * 4, &result, &err);
        }
        per_solve_us[i] = (now_ns() - t0) * 1e-3 / repeats;
    }
    qsort(per_solve_us, (size_t)count, sizeof *per_solve_us, compare_doubles);
    double median = count % 2 ? per_solve_us[count / 2]
                              : 0.5 * (per_solve_us[count / 2 - 1] + per_solve_us[count / 2]);
    printf("RESULT bvhd_ccd targets=%d us_median=%.4f success=%.2f\n", count, median,
           100.0 * reached / count);
    rc = 0;
done:
    ik_chain_free(chain);
    bvh_clip_free(clip);
    free(targets);
    free(per_solve_us);
    return rc;
}

int main(int argc, char **argv)
{
    if (argc == 4 && strcmp(argv[1], "dump") == 0)
        return dump(argv[2], argv[3]);
    if (argc == 3 && strcmp(argv[1], "ccd") == 0)
        return ccd(argv[2]);
    fprintf(stderr, "usage: bench_peers dump CLIP.bvh OUT | bench_peers ccd TARGETS.json\n");
    return 2;
}
