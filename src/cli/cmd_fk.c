/* cmd_fk.c - bvhd fk FILE [--rest | --frame N | --frames A:B[:STEP] | --time T [--loop]]
 *                        [--format json|f32] */
#include <getopt.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "api/encode.h"
#include "api/wire.h"
#include "cli/cli.h"
#include "core/fk.h"
#include "core/sample.h"
#include "server/files.h"

static const char fk_help[] =
    "usage: bvhd fk FILE [--rest | --frame N | --frames A:B[:STEP] | --time T [--loop]]\n"
    "                    [--format json|f32]\n"
    "\n"
    "Forward kinematics: global joint positions (clip units) and orientations\n"
    "(unit quaternions [x, y, z, w]) in the joint order of 'bvhd info'.\n"
    "\n"
    "  --rest             the rest pose (T-pose) from the OFFSETs alone; its\n"
    "                     FRAME has \"frame\": -1\n"
    "  --frame N          frame N (0-based)\n"
    "  --frames A:B[:S]   frames A (inclusive) to B (exclusive), every S-th\n"
    "  --time T           the pose at T seconds, interpolated (slerp) between\n"
    "                     the neighbouring frames; T clamps to the clip\n"
    "  --loop             with --time: wrap T around the clip instead\n"
    "  --format json      (default) {\"name\",\"joints\":[names],\"parents\":[...],\n"
    "                     \"frames\":[FRAME...]}, FRAME = {\"frame\",\"time\",\n"
    "                     \"positions\":[[x,y,z]...],\"orientations\":[[x,y,z,w]...]}\n"
    "  --format f32       raw little-endian float32 positions, frames x joints x 3,\n"
    "                     and nothing else\n"
    "With no selection flag every frame is printed.\n";

typedef enum { SELECT_ALL, SELECT_REST, SELECT_FRAME, SELECT_RANGE, SELECT_TIME } selection;

static int parse_range(const char *text, int *first, int *end, int *step)
{
    char buffer[96];
    if (strlen(text) >= sizeof buffer)
        return -1;
    strcpy(buffer, text);
    char *parts[3] = {buffer, NULL, NULL};
    int count = 1;
    for (char *p = buffer; *p; p++)
        if (*p == ':') {
            if (count == 3)
                return -1;
            *p = '\0';
            parts[count++] = p + 1;
        }
    if (count < 2)
        return -1;
    *step = 1;
    if (cli_parse_int(parts[0], first) || cli_parse_int(parts[1], end))
        return -1;
    if (count == 3 && cli_parse_int(parts[2], step))
        return -1;
    return 0;
}

/* The f32 dump (wire_f32) of `count` doubles, a bounded chunk at a time. */
static void write_f32(FILE *out, const double *values, size_t count)
{
    unsigned char chunk[4096];
    const size_t per_chunk = sizeof chunk / 4;
    for (size_t at = 0; at < count; at += per_chunk) {
        size_t n = count - at < per_chunk ? count - at : per_chunk;
        size_t length = wire_f32(values + at, n, chunk, sizeof chunk);
        fwrite(chunk, 1, length, out);
    }
}

/* ---- whole-clip FK over the machine's cores ---------------------------------- */

/* One thread's share: frames k0..k1-1 of the selection first, first + step,
 * into double outputs (positions, orientations) or, when positions_f32 is
 * set, float32 positions only (fk_frames_f32). */
typedef struct {
    const bvh_clip *clip;
    int first, step, k0, k1;
    double *positions, *orientations;
    float *positions_f32;
} fk_share;

static void *fk_share_run(void *context)
{
    fk_share *share = context;
    size_t joints = (size_t)share->clip->joint_count;
    int from = share->first + share->k0 * share->step;
    int to = share->first + (share->k1 - 1) * share->step + 1;
    if (share->positions_f32)
        fk_frames_f32(share->clip, from, to, share->step,
                      share->positions_f32 + (size_t)share->k0 * joints * 3, NULL);
    else
        fk_frames(share->clip, from, to, share->step,
                  share->positions + (size_t)share->k0 * joints * 3,
                  share->orientations + (size_t)share->k0 * joints * 4);
    return NULL;
}

enum { FK_MAX_THREADS = 8, FK_FRAMES_PER_THREAD = 256 };

/* fk_frames (or, with positions_f32, fk_frames_f32 positions only) of
 * `count` frames split over up to one thread per online CPU (at least
 * FK_FRAMES_PER_THREAD frames each); the core stays single-threaded, each
 * thread runs on its own slice. Falls back to the calling thread when a
 * thread cannot start. */
static void fk_frames_parallel(const bvh_clip *clip, int first, int step, int count,
                               double *positions, double *orientations, float *positions_f32)
{
    long cpus = sysconf(_SC_NPROCESSORS_ONLN);
    int threads = cpus > 1 ? (int)(cpus < FK_MAX_THREADS ? cpus : FK_MAX_THREADS) : 1;
    if (threads > count / FK_FRAMES_PER_THREAD)
        threads = count / FK_FRAMES_PER_THREAD > 1 ? count / FK_FRAMES_PER_THREAD : 1;
    fk_share shares[FK_MAX_THREADS];
    pthread_t ids[FK_MAX_THREADS];
    int started[FK_MAX_THREADS] = {0};
    for (int t = 0; t < threads; t++) {
        shares[t] = (fk_share){clip, first, step, (int)((long long)count * t / threads),
                               (int)((long long)count * (t + 1) / threads), positions,
                               orientations, positions_f32};
        if (shares[t].k1 <= shares[t].k0)
            continue;
        if (t > 0 && pthread_create(&ids[t], NULL, fk_share_run, &shares[t]) == 0)
            started[t] = 1;
    }
    for (int t = 0; t < threads; t++)
        if (!started[t] && shares[t].k1 > shares[t].k0)
            fk_share_run(&shares[t]); /* this thread's share, or one that did not start */
    for (int t = 1; t < threads; t++)
        if (started[t])
            pthread_join(ids[t], NULL);
}

/* --format f32 of a frame range: float32 FK of positions only, written as
 * they are (the dump is little-endian float32, this host's layout). Returns
 * 1 when done (rc set), 0 when this clip or host needs the double path. */
static int write_f32_frames(const bvh_clip *clip, int first, int step, int count, int *rc)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    size_t values = (size_t)count * (size_t)clip->joint_count * 3;
    if (fk_frames_f32(clip, 0, 0, 1, NULL, NULL) == BVHD_E_ARGUMENT)
        return 0;
    float *positions = malloc((values ? values : 1) * sizeof *positions);
    if (positions == NULL) {
        fprintf(stderr, "bvhd: out of memory\n");
        *rc = CLI_EXIT_FAILURE;
        return 1;
    }
    files_populate(positions, values * sizeof *positions);
    if (count > 0)
        fk_frames_parallel(clip, first, step, count, NULL, NULL, positions);
    fwrite(positions, sizeof *positions, values, stdout);
    *rc = fflush(stdout) || ferror(stdout) ? CLI_EXIT_FAILURE : CLI_EXIT_OK;
    free(positions);
    return 1;
#else
    (void)clip; (void)first; (void)step; (void)count; (void)rc;
    return 0;
#endif
}

int cmd_fk(int argc, char **argv)
{
    static const struct option options[] = {
        {"rest", no_argument, NULL, 'r'},   {"frame", required_argument, NULL, 'f'},
        {"frames", required_argument, NULL, 'F'}, {"time", required_argument, NULL, 't'},
        {"loop", no_argument, NULL, 'l'},   {"format", required_argument, NULL, 'o'},
        {"help", no_argument, NULL, 'h'},   {NULL, 0, NULL, 0},
    };
    selection select = SELECT_ALL;
    int selections = 0, frame = 0, first = 0, end = 0, step = 1, loop = 0, f32 = 0;
    double time_s = 0.0;
    optind = 1;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, ":h", options, NULL)) != -1) {
        switch (c) {
        case 'h': fputs(fk_help, stdout); return CLI_EXIT_OK;
        case 'r': select = SELECT_REST; selections++; break;
        case 'f':
            select = SELECT_FRAME; selections++;
            if (cli_parse_int(optarg, &frame))
                return cli_usage_error("fk", "--frame '%s' is not a whole number", optarg);
            break;
        case 'F':
            select = SELECT_RANGE; selections++;
            if (parse_range(optarg, &first, &end, &step))
                return cli_usage_error("fk", "--frames '%s' is not A:B or A:B:STEP", optarg);
            break;
        case 't':
            select = SELECT_TIME; selections++;
            if (cli_parse_double(optarg, &time_s))
                return cli_usage_error("fk", "--time '%s' is not a finite number", optarg);
            break;
        case 'l': loop = 1; break;
        case 'o':
            if (strcmp(optarg, "f32") == 0) f32 = 1;
            else if (strcmp(optarg, "json") == 0) f32 = 0;
            else return cli_usage_error("fk", "--format '%s' is not json or f32", optarg);
            break;
        case ':': return cli_usage_error("fk", "%s needs a value", argv[optind - 1]);
        default: return cli_usage_error("fk", "unknown option '%s'", argv[optind - 1]);
        }
    }
    if (optind != argc - 1)
        return cli_usage_error("fk", "expected exactly one FILE");
    if (selections > 1)
        return cli_usage_error("fk", "choose one of --rest, --frame, --frames, --time");
    if (loop && select != SELECT_TIME)
        return cli_usage_error("fk", "--loop only applies to --time");
    const char *path = argv[optind];
    bvh_clip *clip;
    if (cli_load_clip(path, &clip))
        return CLI_EXIT_USAGE;

    int rc = CLI_EXIT_OK;
    size_t joints = (size_t)clip->joint_count;
    int count = 1;
    if (select == SELECT_ALL) {
        first = 0; end = clip->frame_count; step = 1;
        select = SELECT_RANGE;
    }
    if (select == SELECT_FRAME) {
        first = frame; end = frame + 1; step = 1;
        if (frame < 0 || frame >= clip->frame_count) {
            fprintf(stderr, "%s: frame %d out of range (the clip has %d frames)\n", path, frame,
                    clip->frame_count);
            bvh_clip_free(clip);
            return CLI_EXIT_USAGE;
        }
        select = SELECT_RANGE;
    }
    if (select == SELECT_RANGE) {
        count = fk_range_count(clip, first, end, step);
        if (count < 0) {
            fprintf(stderr, "%s: frames %d:%d:%d is not a range inside the clip's %d frames\n",
                    path, first, end, step, clip->frame_count);
            bvh_clip_free(clip);
            return CLI_EXIT_USAGE;
        }
    }
    if (select == SELECT_TIME && clip->frame_count == 0) {
        fprintf(stderr, "%s: the clip has no frames to sample\n", path);
        bvh_clip_free(clip);
        return CLI_EXIT_USAGE;
    }
    if (f32 && select == SELECT_RANGE && write_f32_frames(clip, first, step, count, &rc)) {
        bvh_clip_free(clip);
        return rc;
    }
    size_t poses = (count ? (size_t)count : 1) * joints;
    double *positions = malloc(poses * 3 * sizeof *positions);
    double *orientations = malloc(poses * 4 * sizeof *orientations);
    double *local = malloc(joints * 7 * sizeof *local);
    files_populate(positions, poses * 3 * sizeof *positions);
    files_populate(orientations, poses * 4 * sizeof *orientations);
    if (positions == NULL || orientations == NULL || local == NULL) {
        fprintf(stderr, "bvhd: out of memory\n");
        rc = CLI_EXIT_FAILURE;
        goto done;
    }
    int frame_numbers_first = first, frame_step = step;
    double time_of_sample = 0.0;
    int sampled_frame = 0;
    if (select == SELECT_REST) {
        fk_rest(clip, positions, orientations);
    } else if (select == SELECT_TIME) {
        double frame_position;
        sample_pose(clip, time_s, loop, local, local + joints * 4, &frame_position);
        fk_pose(clip, local, local + joints * 4, positions, orientations);
        time_of_sample = frame_position * clip->frame_time_s;
        sampled_frame = (int)floor(frame_position);
    } else if (count > 0) {
        fk_frames_parallel(clip, first, step, count, positions, orientations, NULL);
    }
    if (f32) {
        write_f32(stdout, positions, (size_t)count * joints * 3);
        if (fflush(stdout) || ferror(stdout))
            rc = CLI_EXIT_FAILURE;
        goto done;
    }
    char *name = cli_clip_name(path);
    json_t *document = name ? api_fk_document_new(clip, name) : NULL;
    free(name);
    json_t *frames = document ? json_object_get(document, "frames") : NULL;
    for (int k = 0; frames && k < count; k++) {
        int number = select == SELECT_REST ? -1
                   : select == SELECT_TIME ? sampled_frame
                   : frame_numbers_first + k * frame_step;
        double t = select == SELECT_TIME ? time_of_sample
                 : select == SELECT_REST ? 0.0
                 : number * clip->frame_time_s;
        json_t *item = api_frame_new(clip, number, t, positions + (size_t)k * joints * 3,
                                     orientations + (size_t)k * joints * 4);
        if (json_array_append_new(frames, item)) {
            json_decref(document);
            document = NULL;
            break;
        }
    }
    rc = cli_print_json(document);
done:
    free(positions);
    free(orientations);
    free(local);
    bvh_clip_free(clip);
    return rc;
}
