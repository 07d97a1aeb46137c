/* store.c - refcounted immutable clip entries behind a read-write lock. */
#include "server/store.h"

#include <pthread.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "api/wire.h"
#include "core/fk.h"

struct store {
    pthread_rwlock_t lock;
    store_entry **entries; /* sorted by id */
    size_t count, capacity;
    unsigned long generation;
    int json_precision;
};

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
    return s;
}

void store_free(store *s)
{
    if (s == NULL)
        return;
    for (size_t i = 0; i < s->count; i++)
        store_entry_release(s->entries[i]);
    free(s->entries);
    pthread_rwlock_destroy(&s->lock);
    free(s);
}

static void entry_free(store_entry *e)
{
    if (e->frame_json) {
        for (int f = 0; f < e->clip->frame_count; f++)
            free(atomic_load(&e->frame_json[f]));
        free((void *)e->frame_json);
        free((void *)e->frame_json_length);
    }
    free(e->positions);
    free(e->orientations);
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
    size_t joints = (size_t)clip->joint_count, frames = (size_t)clip->frame_count;
    e->id = strdup(id);
    e->positions = malloc((frames ? frames : 1) * joints * 3 * sizeof(double));
    e->orientations = malloc((frames ? frames : 1) * joints * 4 * sizeof(double));
    e->rest_positions = malloc(joints * 3 * sizeof(double));
    e->rest_orientations = malloc(joints * 4 * sizeof(double));
    e->frame_json = calloc(frames ? frames : 1, sizeof *e->frame_json);
    e->frame_json_length = calloc(frames ? frames : 1, sizeof *e->frame_json_length);
    if (!e->id || !e->positions || !e->orientations || !e->rest_positions ||
        !e->rest_orientations || !e->frame_json || !e->frame_json_length) {
        entry_free(e);
        return NULL;
    }
    fk_frames(clip, 0, clip->frame_count, 1, e->positions, e->orientations);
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
    entry->generation = ++s->generation;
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
        s->generation++;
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
    size_t joints = (size_t)e->clip->joint_count;
    memcpy(positions, e->positions + (size_t)frame * joints * 3, joints * 3 * sizeof(double));
    memcpy(orientations, e->orientations + (size_t)frame * joints * 4,
           joints * 4 * sizeof(double));
    return 0;
}

const char *store_frame_json(store_entry *e, int frame, size_t *length_out)
{
    char *text = atomic_load_explicit(&e->frame_json[frame], memory_order_acquire);
    if (text) {
        *length_out = atomic_load_explicit(&e->frame_json_length[frame], memory_order_relaxed);
        return text;
    }
    size_t joints = (size_t)e->clip->joint_count;
    wire_pose pose = {e->clip, frame, frame * e->clip->frame_time_s,
                      e->positions + (size_t)frame * joints * 3,
                      e->orientations + (size_t)frame * joints * 4};
    /* one encode into a buffer sized for the worst number (sign, the
     * digits, '.', "e-308", a separator), a second one in the rare case
     * it is short */
    int digits = e->json_precision > 0 && e->json_precision < 17 ? e->json_precision : 17;
    size_t guess = 96 + joints * 7 * ((size_t)digits + 10);
    text = malloc(guess + 1);
    size_t length = text ? wire_frame_json(&pose, e->json_precision, text, guess) : 0;
    if (length > guess) {
        free(text);
        text = malloc(length + 1);
        if (text == NULL || wire_frame_json(&pose, e->json_precision, text, length) != length)
            length = 0;
    } else if (length > 0) {
        char *fitted = realloc(text, length + 1); /* the text is cached: no slack */
        if (fitted)
            text = fitted;
    }
    if (length == 0) {
        free(text);
        return NULL;
    }
    text[length] = '\0';
    /* store the length first: a reader that sees the pointer sees it too */
    atomic_store_explicit(&e->frame_json_length[frame], length, memory_order_relaxed);
    char *expected = NULL;
    if (!atomic_compare_exchange_strong_explicit(&e->frame_json[frame], &expected, text,
                                                 memory_order_acq_rel, memory_order_acquire)) {
        free(text); /* another thread won; same content */
        text = expected;
    }
    *length_out = length;
    return text;
}

char *store_frames_json(store_entry *e, int from, int step, int count, size_t *length_out)
{
    const char **texts = malloc(((size_t)count + 1) * sizeof *texts);
    size_t *lengths = malloc(((size_t)count + 1) * sizeof *lengths);
    char *body = NULL;
    bool ok = texts && lengths;
    for (int k = 0; ok && k < count; k++)
        ok = (texts[k] = store_frame_json(e, from + k * step, &lengths[k])) != NULL;
    size_t length = ok ? wire_frames_json(texts, lengths, (size_t)count, NULL, 0) : 0;
    if (length && (body = malloc(length + 1)) != NULL) {
        wire_frames_json(texts, lengths, (size_t)count, body, length);
        body[length] = '\0';
        *length_out = length;
    }
    free(texts);
    free(lengths);
    return body;
}
