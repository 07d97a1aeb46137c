/* support.c - file and corpus helpers for the unit tests (see support.h). */
#include "support.h"

#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

char *support_read_file(const char *path, size_t *length_out)
{
    FILE *file = fopen(path, "rb");
    if (file == NULL) {
        print_message("cannot open %s: %s\n", path, strerror(errno));
        return NULL;
    }
    size_t capacity = 1 << 16, length = 0;
    char *data = malloc(capacity);
    while (data != NULL) {
        if (length + 1 >= capacity) {
            char *grown = realloc(data, capacity * 2);
            if (grown == NULL) {
                free(data);
                data = NULL;
                break;
            }
            data = grown;
            capacity *= 2;
        }
        size_t got = fread(data + length, 1, capacity - 1 - length, file);
        length += got;
        if (got == 0)
            break;
    }
    int failed = data == NULL || ferror(file);
    fclose(file);
    if (failed) {
        free(data);
        print_message("cannot read %s\n", path);
        return NULL;
    }
    data[length] = '\0';
    if (length_out)
        *length_out = length;
    return data;
}

char *support_path_join(const char *dir, const char *name)
{
    size_t size = strlen(dir) + 1 + strlen(name) + 1;
    char *path = malloc(size);
    if (path == NULL)
        fail_msg("out of memory joining %s and %s", dir, name);
    snprintf(path, size, "%s/%s", dir, name);
    return path;
}

static int is_directory(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

const char *support_shared_dir(void)
{
    const char *dir = getenv("BVHD_SHARED_BVH");
    if (dir == NULL || dir[0] == '\0')
        dir = "../shared/bvh";
    if (is_directory(dir))
        return dir;
    const char *ci = getenv("CI");
    if (ci != NULL && strcmp(ci, "true") == 0)
        fail_msg("shared BVH corpus %s is absent and CI=true: the corpus is required in CI", dir);
    print_message("SKIP: shared BVH corpus %s is absent (set BVHD_SHARED_BVH); "
                  "skipping the tests that need it\n", dir);
    return NULL;
}

static int compare_names(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

int support_list_bvh(const char *dir, char ***names_out)
{
    *names_out = NULL;
    DIR *d = opendir(dir);
    if (d == NULL)
        fail_msg("cannot list %s: %s", dir, strerror(errno));
    char **names = NULL;
    int count = 0, capacity = 0;
    struct dirent *entry;
    while ((entry = readdir(d)) != NULL) {
        size_t n = strlen(entry->d_name);
        if (n <= 4 || strcmp(entry->d_name + n - 4, ".bvh") != 0)
            continue;
        if (count == capacity) {
            capacity = capacity ? capacity * 2 : 32;
            char **grown = realloc(names, (size_t)capacity * sizeof *grown);
            if (grown == NULL) {
                closedir(d);
                fail_msg("out of memory listing %s", dir);
            }
            names = grown;
        }
        names[count] = strdup(entry->d_name);
        if (names[count] == NULL) {
            closedir(d);
            fail_msg("out of memory listing %s", dir);
        }
        count++;
    }
    closedir(d);
    if (count > 1)
        qsort(names, (size_t)count, sizeof *names, compare_names);
    *names_out = names;
    return count;
}

void support_free_names(char **names, int count)
{
    for (int i = 0; i < count; i++)
        free(names[i]);
    free(names);
}

int support_each_shared_clip(support_clip_check check, void *context)
{
    const char *dir = support_shared_dir();
    if (dir == NULL)
        return -1;
    char **names;
    int count = support_list_bvh(dir, &names);
    if (count == 0)
        fail_msg("the shared corpus %s holds no .bvh file", dir);
    int failures = 0;
    for (int i = 0; i < count; i++) {
        char *path = support_path_join(dir, names[i]);
        bvh_clip *clip = support_load_clip(path);
        free(path);
        failures += check(clip, names[i], context) != 0;
        bvh_clip_free(clip);
    }
    support_free_names(names, count);
    return failures;
}

const char *support_data_dir(void)
{
    static char buffer[4096];
    const char *env = getenv("BVHD_TEST_DATA");
    if (env != NULL && env[0] != '\0')
        return env;
    /* __FILE__ is this file as the compiler was given it: relative to the
     * project root under make ("tests/unit/support.c"), or absolute. */
    const char *file = __FILE__;
    const char *slash = strrchr(file, '/');
    if (slash == NULL)
        snprintf(buffer, sizeof buffer, "../data");
    else
        snprintf(buffer, sizeof buffer, "%.*s/../data", (int)(slash - file), file);
    return buffer;
}

static bvh_clip *parse_or_fail(const char *text, size_t length, const char *what)
{
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    int rc = bvh_parse(text, length, NULL, &clip, &err);
    if (rc != 0 || clip == NULL)
        fail_msg("%s does not load: rc %d (%s), line %d: %s", what, rc, bvhd_code_name(rc),
                 err.line, err.message);
    return clip;
}

bvh_clip *support_load_clip(const char *path)
{
    size_t length;
    char *text = support_read_file(path, &length);
    if (text == NULL)
        fail_msg("cannot read %s", path);
    bvhd_error err = {0};
    bvh_clip *clip = NULL;
    int rc = bvh_parse(text, length, NULL, &clip, &err);
    free(text);
    if (rc != 0 || clip == NULL)
        fail_msg("%s does not load: rc %d (%s), line %d: %s", path, rc, bvhd_code_name(rc),
                 err.line, err.message);
    return clip;
}

bvh_clip *support_parse_text(const char *text)
{
    return parse_or_fail(text, strlen(text), "test text");
}

double support_now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

uint64_t support_random_u64(uint64_t *state)
{
    uint64_t x = *state;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    *state = x;
    return x * UINT64_C(2685821657736338717);
}

double support_random_unit(uint64_t *state)
{
    return (double)(support_random_u64(state) >> 11) * (1.0 / 9007199254740992.0);
}

double support_random_range(uint64_t *state, double lo, double hi)
{
    return lo + (hi - lo) * support_random_unit(state);
}

bvh_clip *support_load_shared(const char *file)
{
    const char *dir = support_shared_dir();
    if (dir == NULL)
        return NULL;
    char *path = support_path_join(dir, file);
    bvh_clip *clip = support_load_clip(path);
    free(path);
    return clip;
}

support_locals support_clip_locals(const bvh_clip *clip)
{
    size_t entries = (size_t)clip->frame_count * (size_t)clip->joint_count;
    support_locals locals;
    locals.rotations = malloc((entries ? entries : 1) * 4 * sizeof(double));
    locals.translations = malloc((entries ? entries : 1) * 3 * sizeof(double));
    assert_non_null(locals.rotations);
    assert_non_null(locals.translations);
    for (int f = 0; f < clip->frame_count; f++) {
        size_t base = (size_t)f * (size_t)clip->joint_count;
        assert_int_equal(bvh_clip_frame_pose(clip, f, locals.rotations + 4 * base,
                                             locals.translations + 3 * base), 0);
    }
    return locals;
}

void support_locals_free(support_locals *locals)
{
    free(locals->rotations);
    free(locals->translations);
    locals->rotations = NULL;
    locals->translations = NULL;
}

bool support_kept_solves_as_new(const bvh_clip *clip, ik_chain *kept, int start, int end,
                                const ik_options *options, const double *in_rotations,
                                const double *in_translations, const double target[3],
                                double *out_rotations, double *out_translations,
                                ik_result results[2])
{
    size_t joints = (size_t)clip->joint_count;
    double *fresh_out = malloc(joints * 7 * sizeof(double));
    assert_non_null(fresh_out);
    ik_chain *fresh;
    assert_int_equal(ik_chain_new(clip, start, end, &fresh, NULL), 0);
    memset(results, 0, 2 * sizeof results[0]);
    assert_int_equal(ik_solve(kept, options, in_rotations, in_translations, target, out_rotations,
                              out_translations, &results[0], NULL), 0);
    assert_int_equal(ik_solve(fresh, options, in_rotations, in_translations, target, fresh_out,
                              fresh_out + 4 * joints, &results[1], NULL), 0);
    bool same = memcmp(out_rotations, fresh_out, joints * 4 * sizeof(double)) == 0 &&
                memcmp(out_translations, fresh_out + 4 * joints, joints * 3 * sizeof(double)) == 0 &&
                results[0].error == results[1].error &&
                results[0].iterations == results[1].iterations &&
                ik_chain_length(kept) == ik_chain_length(fresh);
    ik_chain_free(fresh);
    free(fresh_out);
    return same;
}
