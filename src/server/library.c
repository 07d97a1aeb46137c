/* library.c - the clips directory kept in step with the store.
 *
 * Layers: the pure rule (library_judge) → per-name records of what the
 * rule needs to remember (waiting, refused, inotify marks) → looking at
 * one name (stat, judge, load or remove) → the whole directory.
 */
#include "server/library.h"

#include <ctype.h>
#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

library_time library_now(void)
{
    struct timespec mono, wall;
    clock_gettime(CLOCK_MONOTONIC, &mono);
    clock_gettime(CLOCK_REALTIME, &wall);
    return (library_time){mono.tv_sec + mono.tv_nsec / 1e9, wall.tv_sec + wall.tv_nsec / 1e9};
}

/* ======================================================================
 * the rule
 * ====================================================================== */

library_verdict library_judge(const library_observation *seen, library_time now)
{
    if ((seen->served && files_identity_equal(&seen->current, seen->served)) ||
        (seen->refused && files_identity_equal(&seen->current, seen->refused)))
        return LIBRARY_UNCHANGED;
    if (seen->writing)
        return LIBRARY_WAIT;
    if (seen->written)
        return LIBRARY_LOAD;
    if (seen->pending && files_identity_equal(&seen->current, seen->pending) &&
        now.monotonic_s - seen->pending_since_s >= LIBRARY_SETTLE_S)
        return LIBRARY_LOAD;
    if (now.wall_s - (double)seen->current.mtime_ns / 1e9 >= LIBRARY_AGE_S)
        return LIBRARY_LOAD;
    return LIBRARY_WAIT;
}

/* ======================================================================
 * records: what is remembered about a name between looks
 * ====================================================================== */

typedef struct {
    char name[140];              /* "ID.bvh" */
    bool marked;                 /* an event asks for a look */
    bool writing, written;       /* inotify marks (see library_observation) */
    bool pending;                /* waiting for a second look */
    files_identity pending_id;
    double pending_since_s;
    bool refused;                /* this identity failed to parse */
    files_identity refused_id;
} record;

struct library {
    store *clips;
    const config *cfg;
    metrics *stats;
    pthread_mutex_t writer_lock;
    record *records;
    size_t record_count, record_capacity;
};

library *library_new(store *clips, const config *cfg, metrics *stats)
{
    library *lib = calloc(1, sizeof *lib);
    if (lib == NULL)
        return NULL;
    lib->clips = clips;
    lib->cfg = cfg;
    lib->stats = stats;
    pthread_mutex_init(&lib->writer_lock, NULL);
    return lib;
}

void library_free(library *lib)
{
    if (lib == NULL)
        return;
    pthread_mutex_destroy(&lib->writer_lock);
    free(lib->records);
    free(lib);
}

pthread_mutex_t *library_writer_lock(library *lib)
{
    return &lib->writer_lock;
}

static record *find_record(library *lib, const char *name)
{
    for (size_t i = 0; i < lib->record_count; i++)
        if (strcmp(lib->records[i].name, name) == 0)
            return &lib->records[i];
    return NULL;
}

/* The record of name, made when missing; NULL when out of memory or the
 * name is too long to be a clip's. */
static record *get_record(library *lib, const char *name)
{
    record *r = find_record(lib, name);
    if (r || strlen(name) >= sizeof r->name)
        return r;
    if (lib->record_count == lib->record_capacity) {
        size_t capacity = lib->record_capacity ? lib->record_capacity * 2 : 16;
        record *grown = realloc(lib->records, capacity * sizeof *grown);
        if (grown == NULL)
            return NULL;
        lib->records = grown;
        lib->record_capacity = capacity;
    }
    r = &lib->records[lib->record_count++];
    memset(r, 0, sizeof *r);
    strcpy(r->name, name);
    return r;
}

/* Drop records that remember nothing. */
static void compact_records(library *lib)
{
    size_t kept = 0;
    for (size_t i = 0; i < lib->record_count; i++) {
        record *r = &lib->records[i];
        if (r->marked || r->writing || r->written || r->pending || r->refused)
            lib->records[kept++] = *r;
    }
    lib->record_count = kept;
}

static bool is_clip_name(const char *name)
{
    size_t n = strlen(name);
    return n > 4 && strcmp(name + n - 4, ".bvh") == 0 && name[0] != '.';
}

void library_event(library *lib, const char *name, library_event_kind kind)
{
    if (!is_clip_name(name))
        return;
    record *r = get_record(lib, name);
    if (r == NULL)
        return; /* out of memory: the next rescan looks at it */
    r->marked = true;
    if (kind == LIBRARY_EVENT_WRITING) {
        r->writing = true;
        r->written = false;
    } else if (kind == LIBRARY_EVENT_WRITTEN) {
        r->writing = false;
        r->written = true;
    }
}

void library_forget_writers(library *lib)
{
    for (size_t i = 0; i < lib->record_count; i++)
        lib->records[i].writing = false;
}

double library_next_due(const library *lib)
{
    double due = -1;
    for (size_t i = 0; i < lib->record_count; i++) {
        const record *r = &lib->records[i];
        if (r->pending && !r->writing && (due < 0 || r->pending_since_s + LIBRARY_SETTLE_S < due))
            due = r->pending_since_s + LIBRARY_SETTLE_S;
    }
    return due;
}

/* ======================================================================
 * looking at one name
 * ====================================================================== */

typedef enum { LOOK_NOTHING, LOOK_LOADED, LOOK_REFUSED, LOOK_REMOVED } look_outcome;

static void update_gauge(library *lib)
{
    if (lib->stats)
        atomic_store(&lib->stats->clips_loaded, (long)store_count(lib->clips));
}

/* The identity of path now; false when there is no regular file there. */
static bool identity_now(const char *path, files_identity *out)
{
    struct stat st;
    if (stat(path, &st) || !S_ISREG(st.st_mode))
        return false;
    *out = files_identity_of(&st);
    return true;
}

static void wait_for(record *r, const files_identity *current, library_time now)
{
    if (!r->pending || !files_identity_equal(&r->pending_id, current)) {
        r->pending = true;
        r->pending_id = *current;
        r->pending_since_s = now.monotonic_s;
    }
}

/* The file is gone: remove its clip, unless a writer of this process put
 * one back meanwhile (checked under the writer lock). */
static look_outcome remove_clip(library *lib, const char *path, const char *id)
{
    files_identity ignored;
    int removed = -1;
    pthread_mutex_lock(&lib->writer_lock);
    if (!identity_now(path, &ignored) && (removed = store_remove(lib->clips, id)) == 0)
        update_gauge(lib);
    pthread_mutex_unlock(&lib->writer_lock);
    if (removed != 0)
        return LOOK_NOTHING;
    fprintf(stderr, "bvhd: clip %s removed: %s is gone\n", id, path);
    return LOOK_REMOVED;
}

/* Read, parse and publish the file whose identity was `current`. */
static look_outcome load_clip(library *lib, record *r, const char *path, const char *id,
                              const files_identity *current, bool replacing, bool initial,
                              library_time now)
{
    struct timespec start;
    clock_gettime(CLOCK_MONOTONIC, &start);
    char *text;
    size_t length;
    files_identity after;
    if (files_read_all(path, &text, &length)) {
        if (errno == ENOENT)
            return LOOK_NOTHING; /* gone meanwhile: its event or the next rescan says so */
        fprintf(stderr, "bvhd: clip %s: refused: %s\n", path, strerror(errno));
        r->refused = true;
        r->refused_id = *current;
        return LOOK_REFUSED;
    }
    if (!identity_now(path, &after) || !files_identity_equal(&after, current)) {
        free(text); /* it changed while being read: look again later */
        if (!identity_now(path, &after))
            return LOOK_NOTHING;
        wait_for(r, &after, now);
        return LOOK_NOTHING;
    }
    const config *cfg = lib->cfg;
    bvh_parse_options options = {.max_joints = cfg->max_joints, .max_depth = cfg->max_depth};
    bvh_clip *clip;
    bvhd_error err = {0};
    int rc = bvh_parse(text, length, &options, &clip, &err);
    free(text);
    if (rc) {
        fprintf(stderr, "bvhd: clip refused: %s:%d: %s%s\n", path, err.line, err.message,
                replacing ? " (the clip served under this id stays)" : "");
        r->refused = true;
        r->refused_id = *current;
        return LOOK_REFUSED;
    }
    int joints = clip->joint_count, frames = clip->frame_count;
    for (int w = 0; w < clip->warning_count; w++)
        fprintf(stderr, "bvhd: clip %s: warning: %s\n", id, clip->warnings[w]);
    store_entry *entry = store_entry_new(id, clip, cfg->json_precision); /* takes the clip */
    if (entry == NULL) {
        fprintf(stderr, "bvhd: clip %s: refused: out of memory\n", path);
        return LOOK_REFUSED; /* not remembered: tried again at the next look */
    }
    entry->source = *current;
    int published = -1;
    bool served_already = false;
    pthread_mutex_lock(&lib->writer_lock);
    if (identity_now(path, &after) && files_identity_equal(&after, current)) {
        store_entry *served = store_get(lib->clips, id);
        served_already = served && files_identity_equal(&served->source, current);
        store_entry_release(served);
        if (!served_already && (published = store_publish(lib->clips, entry)) == 0)
            update_gauge(lib);
    }
    pthread_mutex_unlock(&lib->writer_lock);
    if (published != 0) {
        store_entry_release(entry);
        if (published != -1)
            fprintf(stderr, "bvhd: clip %s: refused: out of memory\n", path);
        return LOOK_NOTHING; /* replaced meanwhile: its own look follows */
    }
    r->refused = false;
    struct timespec end;
    clock_gettime(CLOCK_MONOTONIC, &end);
    double ms = (end.tv_sec - start.tv_sec) * 1e3 + (end.tv_nsec - start.tv_nsec) / 1e6;
    fprintf(stderr, "bvhd: clip %s %s: %d joints, %d frames, %.1f ms\n", id,
            initial ? "loaded" : replacing ? "reloaded from clips_dir" : "loaded from clips_dir",
            joints, frames, ms);
    return LOOK_LOADED;
}

/* Look at one name of the directory: load, wait, remove or nothing. */
static look_outcome look(library *lib, const char *name, library_time now, bool initial)
{
    char path[PATH_MAX], id[140];
    if (snprintf(path, sizeof path, "%s/%s", lib->cfg->clips_dir, name) >= (int)sizeof path)
        return LOOK_NOTHING;
    snprintf(id, sizeof id, "%.*s", (int)(strlen(name) - 4), name);
    record *r = find_record(lib, name);
    files_identity current;
    if (!identity_now(path, &current)) {
        if (r) {
            r->pending = r->refused = r->written = r->writing = false;
        }
        return store_valid_id(id) ? remove_clip(lib, path, id) : LOOK_NOTHING;
    }
    if (r == NULL && (r = get_record(lib, name)) == NULL)
        return LOOK_NOTHING; /* out of memory: the next rescan */
    if (!store_valid_id(id)) {
        if (r->refused && files_identity_equal(&r->refused_id, &current))
            return LOOK_NOTHING;
        fprintf(stderr, "bvhd: clip %s: refused: the name is not a valid clip id\n", path);
        r->refused = true;
        r->refused_id = current;
        return LOOK_REFUSED;
    }
    store_entry *served = store_get(lib->clips, id);
    files_identity served_id = served ? served->source : (files_identity){0};
    store_entry_release(served);
    library_observation seen = {
        .current = current, .served = served ? &served_id : NULL,
        .refused = r->refused ? &r->refused_id : NULL, .writing = r->writing,
        .written = r->written || initial, .pending = r->pending ? &r->pending_id : NULL,
        .pending_since_s = r->pending_since_s,
    };
    library_verdict verdict = library_judge(&seen, now);
    if (verdict == LIBRARY_WAIT) {
        wait_for(r, &current, now);
        return LOOK_NOTHING;
    }
    r->pending = false;
    r->written = false;
    if (verdict == LIBRARY_UNCHANGED)
        return LOOK_NOTHING;
    return load_clip(lib, r, path, id, &current, served != NULL, initial, now);
}

void library_look_due(library *lib, library_time now)
{
    /* looking may add records (and move the array): work from the names */
    for (size_t i = 0; i < lib->record_count; i++) {
        record *r = &lib->records[i];
        bool due = r->marked || (r->pending && !r->writing &&
                                 now.monotonic_s >= r->pending_since_s + LIBRARY_SETTLE_S);
        if (!due)
            continue;
        r->marked = false;
        char name[sizeof r->name];
        strcpy(name, r->name);
        look(lib, name, now, false);
    }
    compact_records(lib);
}

/* ======================================================================
 * the whole directory
 * ====================================================================== */

/* A temporary of files_write_atomic (".ID.bvh.XXXXXX", server/files.h)
 * untouched for LIBRARY_STALE_TEMPORARY_S: its writer died before its
 * rename (a live writer's is seconds old: it may be another replica's).
 * Removed, and said so; never loaded either way (it starts with '.'). */
enum { LIBRARY_STALE_TEMPORARY_S = 60 };
static void remove_if_stale_temporary(const char *dir_path, const char *name, library_time now)
{
    size_t n = strlen(name);
    if (n < 13 || name[0] != '.' || name[n - 7] != '.' || strncmp(name + n - 11, ".bvh", 4))
        return;
    for (size_t i = n - 6; i < n; i++)
        if (!isalnum((unsigned char)name[i]))
            return;
    char path[PATH_MAX];
    struct stat st;
    if (snprintf(path, sizeof path, "%s/%s", dir_path, name) >= (int)sizeof path ||
        lstat(path, &st) || !S_ISREG(st.st_mode) ||
        now.wall_s - (double)st.st_mtim.tv_sec < LIBRARY_STALE_TEMPORARY_S)
        return;
    if (unlink(path) == 0)
        fprintf(stderr, "bvhd: removed a stale temporary %s (a writer died before its rename)\n",
                path);
}

static int compare_names(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

static int compare_name_to_entry(const void *key, const void *item)
{
    return strcmp((const char *)key, *(char *const *)item);
}

int library_scan(library *lib, library_time now, bool initial)
{
    const char *dir_path = lib->cfg->clips_dir;
    DIR *dir = opendir(dir_path);
    if (dir == NULL) {
        fprintf(stderr, "bvhd: cannot read clips directory %s: %s\n", dir_path, strerror(errno));
        return -1;
    }
    char **names = NULL;
    size_t count = 0, capacity = 0;
    bool complete = true; /* every name listed: only then may absent clips be removed */
    struct dirent *item;
    while ((item = readdir(dir)) != NULL) {
        remove_if_stale_temporary(dir_path, item->d_name, now);
        if (!is_clip_name(item->d_name))
            continue;
        if (count == capacity) {
            capacity = capacity ? capacity * 2 : 32;
            char **grown = realloc(names, capacity * sizeof *names);
            if (grown == NULL) {
                complete = false;
                break;
            }
            names = grown;
        }
        if ((names[count] = strdup(item->d_name)) != NULL)
            count++;
        else
            complete = false;
    }
    closedir(dir);
    if (count)
        qsort(names, count, sizeof *names, compare_names);
    int loaded = 0, refused = 0;
    struct timespec start;
    clock_gettime(CLOCK_MONOTONIC, &start);
    for (size_t i = 0; i < count; i++) {
        look_outcome outcome = look(lib, names[i], now, initial);
        loaded += outcome == LOOK_LOADED;
        refused += outcome == LOOK_REFUSED;
    }
    /* clips whose file is not listed any more */
    size_t served_count;
    store_entry **served = complete ? store_list(lib->clips, &served_count) : NULL;
    for (size_t i = 0; served && i < served_count; i++) {
        char name[140];
        snprintf(name, sizeof name, "%s.bvh", served[i]->id);
        if (!bsearch(name, names, count, sizeof *names, compare_name_to_entry))
            look(lib, name, now, false);
        store_entry_release(served[i]);
    }
    free(served);
    for (size_t i = 0; i < count; i++)
        free(names[i]);
    free(names);
    compact_records(lib);
    if (initial) {
        struct timespec end;
        clock_gettime(CLOCK_MONOTONIC, &end);
        double ms = (end.tv_sec - start.tv_sec) * 1e3 + (end.tv_nsec - start.tv_nsec) / 1e6;
        fprintf(stderr, "bvhd: %d clips loaded, %d refused, from %s in %.1f ms\n", loaded, refused,
                dir_path, ms);
    }
    update_gauge(lib);
    return (int)store_count(lib->clips);
}
