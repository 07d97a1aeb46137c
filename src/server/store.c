/* store.c - refcounted immutable clip entries behind a read-write lock. */
#include "server/store.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "api/encode.h"
#include "api/jsonw.h"
#include "core/fk.h"

struct store {
    pthread_rwlock_t lock;
    store_entry **entries; /* sorted by id */
    size_t count, capacity;
    atomic_ulong generation; /* written under the write lock; read without a lock */
    int json_precision;
    frame_cache *cache;    /* one reference; each published entry holds one more */
};

/* ---- the text store_frame_json pinned for each thread --------------------- */

static pthread_key_t pin_key;
static pthread_once_t pin_once = PTHREAD_ONCE_INIT;

static void pin_destroy(void *text)
{
    frame_text_release(text);
}

static void pin_init(void)
{
    pthread_key_create(&pin_key, pin_destroy);
}

/* Pin `text` (a reference the caller gives) for this thread, letting go of
 * the one pinned before. */
static void pin(frame_text *text)
{
    pthread_once(&pin_once, pin_init);
    frame_text *before = pthread_getspecific(pin_key);
    pthread_setspecific(pin_key, text);
    frame_text_release(before);
}

int store_valid_id(const char *id)
{
    size_t n = strlen(id);
    if (n == 0 || n > 128 || id[0] == '.')
        return 0;
    for (size_t i = 0; i < n; i++) {
        char c = id[i];
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
              c == '_' || c == '-' || c == '.'))
            return 0;
    }
    return 1;
}

store *store_new(int json_precision)
{
    store *s = calloc(1, sizeof *s);
    if (s == NULL)
        return NULL;
    pthread_rwlock_init(&s->lock, NULL);
    s->json_precision = json_precision;
    s->cache = frame_cache_new((size_t)STORE_FRAME_CACHE_DEFAULT_MB << 20);
    if (s->cache == NULL) {
        pthread_rwlock_destroy(&s->lock);
        free(s);
        return NULL;
    }
    return s;
}

void store_set_frame_cache_bytes(store *s, size_t bytes)
{
    frame_cache_set_limit(s->cache, bytes);
}

void store_frame_cache_stats(store *s, frame_cache_stats *out)
{
    frame_cache_stats_get(s->cache, out);
}

void store_free(store *s)
{
    if (s == NULL)
        return;
    for (size_t i = 0; i < s->count; i++)
        store_entry_release(s->entries[i]);
    free(s->entries);
    frame_cache_release(s->cache);
    pthread_rwlock_destroy(&s->lock);
    free(s);
    pin(NULL);
}

static void entry_free(store_entry *e)
{
    if (e->cache) {
        frame_cache_drop_owner(e->cache, e);
        frame_cache_release(e->cache);
    }
    ik_clip_cache_free(e->ik);
    free(e->rest_positions);
    free(e->rest_orientations);
    bvh_clip_free(e->clip);
    free(e->id);
    free(e);
}

store_entry *store_entry_new(const char *id, bvh_clip *clip, int json_precision)
{
    store_entry *e = calloc(1, sizeof *e);
    if (e == NULL) {
        bvh_clip_free(clip);
        return NULL;
    }
    e->clip = clip;
    atomic_init(&e->references, 1);
    e->json_precision = json_precision;
    size_t joints = (size_t)clip->joint_count;
    e->id = strdup(id);
    e->rest_positions = malloc((joints ? joints : 1) * 3 * sizeof(double));
    e->rest_orientations = malloc((joints ? joints : 1) * 4 * sizeof(double));
    if (!e->id || !e->rest_positions || !e->rest_orientations ||
        ik_clip_cache_new(clip, &e->ik, NULL)) {
        entry_free(e);
        return NULL;
    }
    fk_rest(clip, e->rest_positions, e->rest_orientations);
    e->height = bvh_clip_height(clip);
    return e;
}

void store_entry_retain(store_entry *entry)
{
    atomic_fetch_add_explicit(&entry->references, 1, memory_order_relaxed);
}

void store_entry_release(store_entry *entry)
{
    if (entry && atomic_fetch_sub_explicit(&entry->references, 1, memory_order_acq_rel) == 1)
        entry_free(entry);
}

/* Index of id, or of where it would go (*found says which). */
static size_t find(const store *s, const char *id, int *found)
{
    size_t lo = 0, hi = s->count;
    while (lo < hi) {
        size_t mid = (lo + hi) / 2;
        int c = strcmp(s->entries[mid]->id, id);
        if (c == 0) {
            *found = 1;
            return mid;
        }
        if (c < 0)
            lo = mid + 1;
        else
            hi = mid;
    }
    *found = 0;
    return lo;
}

int store_publish(store *s, store_entry *entry)
{
    store_entry *old = NULL;
    pthread_rwlock_wrlock(&s->lock);
    entry->generation = atomic_fetch_add(&s->generation, 1) + 1;
    if (entry->cache == NULL) { /* before any other thread can see the entry */
        entry->cache = s->cache;
        frame_cache_retain(s->cache);
    }
    int found;
    size_t at = find(s, entry->id, &found);
    if (found) {
        old = s->entries[at];
        s->entries[at] = entry;
    } else {
        if (s->count == s->capacity) {
            size_t capacity = s->capacity ? s->capacity * 2 : 16;
            store_entry **grown = realloc(s->entries, capacity * sizeof *grown);
            if (grown == NULL) {
                pthread_rwlock_unlock(&s->lock);
                return BVHD_E_NOMEM;
            }
            s->entries = grown;
            s->capacity = capacity;
        }
        memmove(s->entries + at + 1, s->entries + at, (s->count - at) * sizeof *s->entries);
        s->entries[at] = entry;
        s->count++;
    }
    pthread_rwlock_unlock(&s->lock);
    store_entry_release(old);
    return 0;
}

int store_remove(store *s, const char *id)
{
    store_entry *old = NULL;
    pthread_rwlock_wrlock(&s->lock);
    int found;
    size_t at = find(s, id, &found);
    if (found) {
        old = s->entries[at];
        memmove(s->entries + at, s->entries + at + 1, (s->count - at - 1) * sizeof *s->entries);
        s->count--;
        atomic_fetch_add(&s->generation, 1);
    }
    pthread_rwlock_unlock(&s->lock);
    store_entry_release(old);
    return found ? 0 : BVHD_E_NOT_FOUND;
}

store_entry *store_get(store *s, const char *id)
{
    store_entry *e = NULL;
    pthread_rwlock_rdlock(&s->lock);
    int found;
    size_t at = find(s, id, &found);
    if (found) {
        e = s->entries[at];
        store_entry_retain(e);
    }
    pthread_rwlock_unlock(&s->lock);
    return e;
}

store_entry **store_list(store *s, size_t *count_out)
{
    pthread_rwlock_rdlock(&s->lock);
    store_entry **list = malloc((s->count ? s->count : 1) * sizeof *list);
    size_t count = 0;
    if (list) {
        for (size_t i = 0; i < s->count; i++) {
            list[i] = s->entries[i];
            store_entry_retain(list[i]);
        }
        count = s->count;
    }
    pthread_rwlock_unlock(&s->lock);
    *count_out = count;
    return list;
}

unsigned long store_generation(const store *s)
{
    return atomic_load_explicit(&s->generation, memory_order_acquire);
}

size_t store_count(store *s)
{
    pthread_rwlock_rdlock(&s->lock);
    size_t n = s->count;
    pthread_rwlock_unlock(&s->lock);
    return n;
}

int store_entry_pose(const store_entry *e, int frame, double *positions, double *orientations)
{
    if (frame < 0 || frame >= e->clip->frame_count)
        return BVHD_E_RANGE;
    return fk_frame(e->clip, frame, positions, orientations);
}

/* ---- each thread's scratch for encoding ----------------------------------
 * A frame is encoded into a buffer the thread keeps (with room for its pose)
 * and then copied into a text of its exact length, so a cached text is one
 * allocation of the size it is charged for: no per-miss pose buffer and no
 * oversized text shrunk afterwards, which left a hole beside every cached
 * text and made the cache's resident size grow past its bound. The scratch
 * is bounded by the largest clip's frame (max_joints) and freed with its
 * thread. */

typedef struct {
    double *pose;          /* pose_capacity values */
    size_t pose_capacity;
    char *text;            /* text_capacity bytes */
    size_t text_capacity;
} scratch;

static pthread_key_t scratch_key;
static pthread_once_t scratch_once = PTHREAD_ONCE_INIT;

static void scratch_destroy(void *p)
{
    scratch *sc = p;
    free(sc->pose);
    free(sc->text);
    free(sc);
}

static void scratch_init(void)
{
    pthread_key_create(&scratch_key, scratch_destroy);
}

/* This thread's scratch with room for `pose_values` doubles and
 * `text_bytes` bytes, or NULL when out of memory. */
static scratch *thread_scratch(size_t pose_values, size_t text_bytes)
{
    pthread_once(&scratch_once, scratch_init);
    scratch *sc = pthread_getspecific(scratch_key);
    if (sc == NULL) {
        if ((sc = calloc(1, sizeof *sc)) == NULL)
            return NULL;
        if (pthread_setspecific(scratch_key, sc)) {
            free(sc);
            return NULL;
        }
    }
    if (sc->pose_capacity < pose_values) {
        double *grown = realloc(sc->pose, pose_values * sizeof *grown);
        if (grown == NULL)
            return NULL;
        sc->pose = grown;
        sc->pose_capacity = pose_values;
    }
    if (sc->text_capacity < text_bytes) {
        char *grown = realloc(sc->text, text_bytes);
        if (grown == NULL)
            return NULL;
        sc->text = grown;
        sc->text_capacity = text_bytes;
    }
    return sc;
}

/* Encode frame n of e (FK now, into the thread's scratch pose) into `w`;
 * false when out of memory. */
static bool write_frame(store_entry *e, int frame, jsonw *w)
{
    size_t joints = (size_t)e->clip->joint_count;
    scratch *sc = thread_scratch((joints ? joints : 1) * 7, 0);
    if (sc == NULL)
        return false;
    double *pose = sc->pose;
    fk_frame(e->clip, frame, pose, pose + joints * 3);
    api_frame_write(w, e->clip, frame, frame * e->clip->frame_time_s, pose, pose + joints * 3);
    return true;
}

/* The FRAME text of frame n encoded now: a new text of its exact length,
 * or NULL. */
static frame_text *encode_frame(store_entry *e, int frame)
{
    /* one encode into scratch sized for the worst number (sign, the
     * digits, '.', "e-308", a separator), a second one in the rare case it
     * is short */
    size_t joints = (size_t)e->clip->joint_count;
    int digits = e->json_precision > 0 && e->json_precision < 17 ? e->json_precision : 17;
    size_t need = 96 + joints * 7 * ((size_t)digits + 10);
    for (int attempt = 0; attempt < 2; attempt++) {
        scratch *sc = thread_scratch((joints ? joints : 1) * 7, need);
        if (sc == NULL)
            return NULL;
        jsonw w;
        jsonw_init(&w, sc->text, sc->text_capacity, e->json_precision);
        if (!write_frame(e, frame, &w))
            return NULL;
        size_t length = jsonw_finish(&w);
        if (length == 0)
            return NULL;
        if (length <= sc->text_capacity) {
            frame_text *text = frame_text_new(length);
            if (text)
                memcpy(text->data, sc->text, length);
            return text;
        }
        need = length;
    }
    return NULL;
}

frame_text *store_frame_text(store_entry *e, int frame)
{
    if (frame < 0 || frame >= e->clip->frame_count)
        return NULL;
    frame_text *text = e->cache ? frame_cache_get(e->cache, e, e->generation, frame) : NULL;
    if (text)
        return text;
    text = encode_frame(e, frame);
    if (text == NULL || e->cache == NULL)
        return text;
    frame_text *kept = frame_cache_put(e->cache, e, e->generation, frame, text);
    frame_text_release(text);
    return kept;
}

const char *store_frame_json(store_entry *e, int frame, size_t *length_out)
{
    frame_text *text = store_frame_text(e, frame);
    if (text == NULL)
        return NULL;
    pin(text);
    *length_out = text->length;
    return text->data;
}

char *store_frames_json(store_entry *e, int from, int step, int count, size_t *length_out)
{
    size_t joints = (size_t)e->clip->joint_count;
    jsonw w;
    jsonw_init_growing(&w, 64 + (size_t)(count > 0 ? count : 0) * (96 + joints * 7 * 12),
                       e->json_precision);
    jsonw_object_begin(&w);
    jsonw_key(&w, "frames");
    jsonw_array_begin(&w);
    bool ok = true;
    for (int k = 0; ok && k < count; k++) {
        int frame = from + k * step;
        frame_text *text = e->cache ? frame_cache_get(e->cache, e, e->generation, frame) : NULL;
        if (text) {
            jsonw_raw(&w, text->data, text->length);
            frame_text_release(text);
        } else {
            ok = write_frame(e, frame, &w);
        }
    }
    jsonw_array_end(&w);
    jsonw_object_end(&w);
    if (!ok) {
        jsonw_discard(&w);
        return NULL;
    }
    return jsonw_take(&w, length_out);
}
