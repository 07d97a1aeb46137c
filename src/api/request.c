/* request.c - decode queries, bodies and stream messages into structs.
 *
 * Layers: JSON paths and typed field readers → the IK goal (shared by
 * POST /ik and the stream) → HTTP queries → POST /ik → POST
 * /clips/{id}/retarget → stream messages.
 */
#include "api/request.h"

#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/number.h"

/* ======================================================================
 * paths and fields
 * ====================================================================== */

enum { PATH_MAX_TEXT = 96 };

/* "$" + ".key" or "[index]" */
static void path_key(char out[PATH_MAX_TEXT], const char *base, const char *key)
{
    snprintf(out, PATH_MAX_TEXT, "%s.%.40s", base, key);
}

static void path_index(char out[PATH_MAX_TEXT], const char *base, size_t index)
{
    snprintf(out, PATH_MAX_TEXT, "%s[%zu]", base, index);
}

static api_code bad(api_error *err, const char *path, const char *what)
{
    return api_fail(err, API_E_BAD_ARGUMENT, "%s: %s", path, what);
}

/* Refuse any key of `object` that is not in `known` (NULL-terminated);
 * when `values` is not NULL, values[i] is the value of key known[i] (or
 * stays as it is: NULL from the caller when absent). One pass over the
 * object instead of a hash lookup per field. */
static api_code collect_fields(json_t *object, const char *base, const char *const *known,
                               json_t **values, api_error *err)
{
    const char *key;
    json_t *value;
    json_object_foreach(object, key, value) {
        int found = -1;
        for (int k = 0; known[k] && found < 0; k++)
            if (key[0] == known[k][0] && strcmp(key, known[k]) == 0)
                found = k;
        if (found < 0) {
            char path[PATH_MAX_TEXT];
            path_key(path, base, key);
            return bad(err, path, "unknown field");
        }
        if (values)
            values[found] = value;
    }
    return API_OK;
}

static api_code only_known(json_t *object, const char *base, const char *const *known,
                           api_error *err)
{
    return collect_fields(object, base, known, NULL, err);
}

/* Field readers: absent fields leave *out as it is and return API_OK. */

/* The readers take the field's value (NULL: absent); `key` names it in
 * errors. The object_* wrappers look it up in an object first. */
static api_code read_number_v(json_t *v, const char *base, const char *key, double lo,
                              double hi, const char *what, double *out, bool *present,
                              api_error *err)
{
    if (present)
        *present = v != NULL;
    if (v == NULL)
        return API_OK;
    double x = json_is_number(v) ? json_number_value(v) : NAN;
    if (!(isfinite(x) && x >= lo && x <= hi)) {
        char path[PATH_MAX_TEXT];
        path_key(path, base, key);
        return bad(err, path, what);
    }
    *out = x;
    return API_OK;
}

static api_code read_number(json_t *object, const char *base, const char *key, double lo,
                            double hi, const char *what, double *out, bool *present,
                            api_error *err)
{
    return read_number_v(json_object_get(object, key), base, key, lo, hi, what, out, present,
                         err);
}

static api_code read_integer_v(json_t *v, const char *base, const char *key, long long lo,
                               long long hi, const char *what, long long *out, bool *present,
                               api_error *err)
{
    if (present)
        *present = v != NULL;
    if (v == NULL)
        return API_OK;
    if (!json_is_integer(v) || json_integer_value(v) < lo || json_integer_value(v) > hi) {
        char path[PATH_MAX_TEXT];
        path_key(path, base, key);
        return bad(err, path, what);
    }
    *out = json_integer_value(v);
    return API_OK;
}

static api_code read_integer(json_t *object, const char *base, const char *key, long long lo,
                             long long hi, const char *what, long long *out, bool *present,
                             api_error *err)
{
    return read_integer_v(json_object_get(object, key), base, key, lo, hi, what, out, present,
                          err);
}

static api_code read_bool_v(json_t *v, const char *base, const char *key, bool *out,
                            api_error *err)
{
    if (v == NULL)
        return API_OK;
    if (!json_is_boolean(v)) {
        char path[PATH_MAX_TEXT];
        path_key(path, base, key);
        return bad(err, path, "must be true or false");
    }
    *out = json_is_true(v);
    return API_OK;
}

static api_code read_bool(json_t *object, const char *base, const char *key, bool *out,
                          api_error *err)
{
    return read_bool_v(json_object_get(object, key), base, key, out, err);
}

/* A string of at most size - 1 bytes (no NUL inside) into out. */
static api_code read_string_v(json_t *v, const char *base, const char *key, bool required,
                              const char *what, char *out, size_t size, api_error *err)
{
    if (v == NULL && !required)
        return API_OK;
    if (!json_is_string(v) || json_string_length(v) >= size ||
        strlen(json_string_value(v)) != json_string_length(v)) {
        char path[PATH_MAX_TEXT];
        path_key(path, base, key);
        return bad(err, path, what);
    }
    memcpy(out, json_string_value(v), json_string_length(v) + 1);
    return API_OK;
}

static api_code read_string(json_t *object, const char *base, const char *key, bool required,
                            const char *what, char *out, size_t size, api_error *err)
{
    return read_string_v(json_object_get(object, key), base, key, required, what, out, size,
                         err);
}

/* [x, y, z] of finite numbers. */
static api_code read_point_v(json_t *v, const char *base, const char *key, bool required,
                             double point[3], bool *present, api_error *err)
{
    if (present)
        *present = v != NULL;
    if (v == NULL && !required)
        return API_OK;
    bool fits = json_is_array(v) && json_array_size(v) == 3;
    for (size_t i = 0; fits && i < 3; i++) {
        json_t *c = json_array_get(v, i);
        fits = json_is_number(c) && isfinite(json_number_value(c));
        if (fits)
            point[i] = json_number_value(c);
    }
    if (!fits) { /* the path is written only for the error */
        char path[PATH_MAX_TEXT];
        path_key(path, base, key);
        return bad(err, path, "must be [x, y, z] of finite numbers");
    }
    return API_OK;
}

static api_code read_point(json_t *object, const char *base, const char *key, bool required,
                           double point[3], bool *present, api_error *err)
{
    return read_point_v(json_object_get(object, key), base, key, required, point, present, err);
}

/* Parse JSON text into an object; bad_json with line and column. */
static json_t *load_object(const char *text, size_t length, const char *const *known,
                           api_error *err)
{
    json_error_t jerr;
    json_t *root = json_loadb(text ? text : "", length, JSON_REJECT_DUPLICATES, &jerr);
    if (root == NULL) {
        api_fail(err, API_E_BAD_JSON, "malformed JSON at line %d, column %d: %s", jerr.line,
                 jerr.column, jerr.text);
        if (err) {
            err->line = jerr.line;
            err->column = jerr.column;
        }
        return NULL;
    }
    if (!json_is_object(root)) {
        json_decref(root);
        bad(err, "$", "must be a JSON object");
        return NULL;
    }
    if (known && only_known(root, "$", known, err)) {
        json_decref(root);
        return NULL;
    }
    return root;
}

/* ======================================================================
 * the IK goal
 * ====================================================================== */

#define IK_GOAL_FIELDS \
    "start", "end", "target", "space", "solver", "iterations", "tolerance", "damping", "pole", \
        "limits"
/* the indices of IK_GOAL_FIELDS (read_goal's values) */
enum { G_START, G_END, G_TARGET, G_SPACE, G_SOLVER, G_ITERATIONS, G_TOLERANCE, G_DAMPING, G_POLE,
       G_LIMITS, G_COUNT };

static api_code read_limits(json_t *list, ik_goal *goal, api_error *err)
{
    static const char *const known[] = {"joint", "max_angle", "euler_min", "euler_max", NULL};
    goal->limits_mode = IK_LIMITS_HUMAN; /* the default when absent */
    if (list == NULL)
        return API_OK;
    if (json_is_string(list)) {
        int mode = ik_limits_mode_parse(json_string_value(list));
        if (mode < 0 || strlen(json_string_value(list)) != json_string_length(list))
            return bad(err, "$.limits", "must be \"human\", \"none\" or an array of limits");
        goal->limits_mode = (ik_limits_mode)mode;
        return API_OK;
    }
    if (!json_is_array(list) || json_array_size(list) > IK_MAX_LIMITS) {
        char message[96];
        snprintf(message, sizeof message,
                 "must be \"human\", \"none\" or an array of at most %d objects", IK_MAX_LIMITS);
        return bad(err, "$.limits", message);
    }
    goal->limits_mode = IK_LIMITS_EXPLICIT;
    size_t i;
    json_t *item;
    json_array_foreach(list, i, item) {
        char path[PATH_MAX_TEXT];
        path_index(path, "$.limits", i);
        if (!json_is_object(item))
            return bad(err, path, "must be an object {\"joint\", \"max_angle\" and/or "
                                  "\"euler_min\" + \"euler_max\"}");
        ik_named_limit *limit = &goal->limits[i];
        memset(limit, 0, sizeof *limit);
        api_code rc = only_known(item, path, known, err);
        if (!rc)
            rc = read_string(item, path, "joint", true, "must be a joint name", limit->joint,
                             sizeof limit->joint, err);
        if (!rc)
            rc = read_number(item, path, "max_angle", 1e-300, 360,
                             "must be a positive number of degrees (at most 360)",
                             &limit->max_angle_deg, NULL, err);
        bool has_min = false, has_max = false;
        if (!rc)
            rc = read_point(item, path, "euler_min", false, limit->euler_min_deg, &has_min, err);
        if (!rc)
            rc = read_point(item, path, "euler_max", false, limit->euler_max_deg, &has_max, err);
        if (!rc && has_min != has_max)
            rc = bad(err, path, "needs both euler_min and euler_max as [a, b, c] degrees");
        if (!rc && !has_min && limit->max_angle_deg == 0)
            rc = bad(err, path, "needs max_angle, or euler_min and euler_max");
        if (rc)
            return rc;
        limit->has_euler_range = has_min;
    }
    goal->limit_count = (int)json_array_size(list);
    return API_OK;
}

/* The IK fields shared by POST /ik and the stream's "ik" message. */
/* Zero a goal but its table of limits (13 KB, written up to limit_count
 * by read_limits and read no further by anyone). */
static void goal_clear(ik_goal *goal)
{
    memset(goal, 0, offsetof(ik_goal, limits));
}

/* The goal from the values of IK_GOAL_FIELDS (g[G_...], NULL: absent). */
static api_code read_goal(json_t *const g[G_COUNT], ik_goal *goal, api_error *err)
{
    goal_clear(goal);
    api_code rc = read_string_v(g[G_START], "$", "start", true, "must be a joint name",
                                goal->start, sizeof goal->start, err);
    if (!rc)
        rc = read_string_v(g[G_END], "$", "end", true, "must be a joint name", goal->end,
                           sizeof goal->end, err);
    if (!rc)
        rc = read_point_v(g[G_TARGET], "$", "target", true, goal->target, NULL, err);
    if (rc)
        return rc;
    json_t *space = g[G_SPACE];
    if (space) {
        const char *name = json_string_value(space);
        if (name && strcmp(name, "world") == 0)
            goal->space = IK_SPACE_WORLD;
        else if (name && strcmp(name, "root") == 0)
            goal->space = IK_SPACE_ROOT;
        else
            return bad(err, "$.space", "must be \"world\" or \"root\"");
    }
    json_t *solver = g[G_SOLVER];
    if (solver) {
        int id = json_is_string(solver) ? ik_solver_parse(json_string_value(solver)) : -1;
        if (id < 0)
            return bad(err, "$.solver", "must be one of ccd, fabrik, dls, two_bone");
        goal->options.solver = (ik_solver)id;
    }
    long long iterations = 0;
    /* a constant, not an snprintf per request */
    _Static_assert(IK_MAX_ITERATIONS == 10000, "the message below names IK_MAX_ITERATIONS");
    rc = read_integer_v(g[G_ITERATIONS], "$", "iterations", 1, IK_MAX_ITERATIONS,
                        "must be an integer from 1 to 10000", &iterations, NULL, err);
    goal->options.max_iterations = (int)iterations;
    if (!rc)
        rc = read_number_v(g[G_TOLERANCE], "$", "tolerance", 1e-300, 1e300,
                           "must be a positive number (clip units)", &goal->options.tolerance,
                           NULL, err);
    if (!rc)
        rc = read_number_v(g[G_DAMPING], "$", "damping", 1e-300, 1e300,
                           "must be a positive number", &goal->options.damping, NULL, err);
    if (!rc)
        rc = read_point_v(g[G_POLE], "$", "pole", false, goal->options.pole,
                          &goal->options.has_pole, err);
    if (!rc)
        rc = read_limits(g[G_LIMITS], goal, err);
    return rc;
}

/* ======================================================================
 * HTTP queries
 * ====================================================================== */

/* The value of ?name, or NULL; *present says whether it was given. */
static const char *param(const api_query *query, const char *name, bool *present)
{
    *present = false;
    for (int i = 0; query && i < query->count; i++)
        if (strcmp(query->params[i].name, name) == 0) {
            *present = true;
            return query->params[i].value ? query->params[i].value : "";
        }
    return NULL;
}

static api_code params_known(const api_query *query, const char *const *known, api_error *err)
{
    for (int i = 0; query && i < query->count; i++) {
        bool ok = false;
        for (const char *const *k = known; *k && !ok; k++)
            ok = strcmp(query->params[i].name, *k) == 0;
        if (!ok)
            return api_fail(err, API_E_BAD_ARGUMENT, "?%.40s: unknown parameter%s",
                            query->params[i].name,
                            known[0] ? "" : " (this route takes none)");
    }
    return API_OK;
}

static int whole_number(const char *text, long long lo, long long hi, long long *out)
{
    if (text == NULL || *text == '\0' || *text == '+' || *text == ' ')
        return -1;
    char *end;
    errno = 0;
    long long v = strtoll(text, &end, 10);
    if (*end || errno || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

int api_decode_no_params(const api_query *query, api_error *err)
{
    static const char *const known[] = {NULL};
    return params_known(query, known, err);
}

int api_decode_frames(const api_query *query, frames_request *out, api_error *err)
{
    static const char *const known[] = {"from", "to", "step", NULL};
    *out = (frames_request){.from = 0, .to = -1, .step = 1};
    api_code rc = params_known(query, known, err);
    if (rc)
        return rc;
    static const struct {
        const char *name;
        long long lo;
        const char *what;
    } fields[] = {
        {"from", 0, "must be a whole number >= 0"},
        {"to", 0, "must be a whole number >= 0"},
        {"step", 1, "must be a whole number >= 1"},
    };
    long long *targets[] = {&out->from, &out->to, &out->step};
    for (size_t i = 0; i < sizeof fields / sizeof fields[0]; i++) {
        bool present;
        const char *text = param(query, fields[i].name, &present);
        if (present && whole_number(text, fields[i].lo, INT_MAX, targets[i]))
            return api_fail(err, API_E_BAD_ARGUMENT, "?%s: %s", fields[i].name, fields[i].what);
    }
    if (out->to >= 0 && out->to < out->from)
        return api_fail(err, API_E_BAD_ARGUMENT, "?to: must not be below from (%lld)", out->from);
    return API_OK;
}

int api_decode_pose(const api_query *query, pose_request *out, api_error *err)
{
    static const char *const known[] = {"t", "loop", NULL};
    *out = (pose_request){0};
    api_code rc = params_known(query, known, err);
    if (rc)
        return rc;
    bool present;
    const char *t = param(query, "t", &present);
    size_t length = t ? strlen(t) : 0;
    if (t == NULL || length == 0 || number_parse(t, t + length, &out->t) != t + length ||
        !isfinite(out->t))
        return api_fail(err, API_E_BAD_ARGUMENT,
                        "?t: must be a finite number of seconds, for example ?t=1.25");
    const char *loop = param(query, "loop", &present);
    if (present) {
        if (!strcmp(loop, "1") || !strcmp(loop, "true"))
            out->loop = true;
        else if (!strcmp(loop, "0") || !strcmp(loop, "false"))
            out->loop = false;
        else
            return api_fail(err, API_E_BAD_ARGUMENT, "?loop: must be 1, 0, true or false");
    }
    return API_OK;
}

/* ======================================================================
 * POST /ik
 * ====================================================================== */

void api_ik_http_request_fini(ik_http_request *request)
{
    free(request->channels);
    request->channels = NULL;
    request->ik.channels = NULL;
}

int api_decode_ik(const char *body, size_t length, ik_http_request *out, api_error *err)
{
    static const char *const known[] = {"clip", "frame", "t", "loop", "rest", "channels",
                                        IK_GOAL_FIELDS, NULL};
    enum { K_CLIP, K_FRAME, K_T, K_LOOP, K_REST, K_CHANNELS, K_GOAL, K_COUNT = K_GOAL + G_COUNT };
    _Static_assert(sizeof known / sizeof known[0] == K_COUNT + 1, "known[] and K_ agree");
    /* all zero but the goal's limits table (see goal_clear) */
    memset(out->clip, 0, sizeof out->clip);
    ik_goal *goal = &out->ik.goal;
    goal_clear(goal);
    memset((char *)&out->ik + offsetof(ik_request, source), 0,
           sizeof out->ik - offsetof(ik_request, source));
    out->channels = NULL;
    out->channel_count = 0;
    json_t *object = load_object(body, length, NULL, err);
    if (object == NULL)
        return err ? err->code : API_E_BAD_JSON;
    json_t *values[K_COUNT] = {0};
    if (collect_fields(object, "$", known, values, err)) {
        json_decref(object);
        return err ? err->code : API_E_BAD_JSON; /* as load_object refusing it */
    }
    api_code rc = read_string_v(values[K_CLIP], "$", "clip", true, "must be a clip id string",
                                out->clip, sizeof out->clip, err);
    json_t *frame = values[K_FRAME], *t = values[K_T], *rest = values[K_REST],
           *channels = values[K_CHANNELS];
    if (!rc && (frame != NULL) + (t != NULL) + (rest != NULL) + (channels != NULL) > 1)
        rc = bad(err, "$", "give at most one of \"frame\", \"t\", \"rest\" and \"channels\"");
    if (!rc && values[K_LOOP] && t == NULL)
        rc = bad(err, "$.loop", "applies to \"t\" only");
    ik_request *ik = &out->ik;
    if (!rc)
        rc = read_goal(values + K_GOAL, &ik->goal, err);
    if (rc) {
        /* nothing more */
    } else if (frame) {
        long long n = 0;
        rc = read_integer_v(frame, "$", "frame", 0, INT_MAX, "must be a frame number (>= 0)", &n,
                            NULL, err);
        ik->source = IK_POSE_FRAME;
        ik->frame = (int)n;
    } else if (t) {
        rc = read_number_v(t, "$", "t", -1e300, 1e300, "must be a finite number of seconds",
                           &ik->time_s, NULL, err);
        if (!rc)
            rc = read_bool_v(values[K_LOOP], "$", "loop", &ik->loop, err);
        ik->source = IK_POSE_TIME;
    } else if (rest) {
        if (!json_is_true(rest))
            rc = bad(err, "$.rest", "must be true when given");
        ik->source = IK_POSE_REST;
    } else if (channels) {
        size_t count = json_array_size(channels);
        if (!json_is_array(channels) || count == 0 || count > 1u << 20) {
            rc = bad(err, "$.channels", "must be an array of numbers (one MOTION row)");
        } else if ((out->channels = malloc(count * sizeof *out->channels)) == NULL) {
            rc = api_fail(err, API_E_NO_MEMORY, "out of memory");
        } else {
            out->channel_count = (int)count;
            for (size_t i = 0; !rc && i < count; i++) {
                json_t *v = json_array_get(channels, i);
                if (!json_is_number(v) || !isfinite(json_number_value(v))) {
                    char path[PATH_MAX_TEXT];
                    path_index(path, "$.channels", i);
                    rc = bad(err, path, "must be a finite number");
                } else {
                    out->channels[i] = json_number_value(v);
                }
            }
            ik->source = IK_POSE_CHANNELS;
            ik->channels = out->channels;
        }
    } else {
        ik->source = IK_POSE_FRAME; /* frame 0, or the rest pose of a clip without frames */
        ik->frame = -1;
    }
    json_decref(object);
    if (rc)
        api_ik_http_request_fini(out);
    return rc;
}

/* ======================================================================
 * POST /clips/{id}/retarget
 * ====================================================================== */

int api_decode_retarget(const char *body, size_t length, retarget_request *out, api_error *err)
{
    static const char *const known[] = {"onto", "id", NULL};
    memset(out, 0, sizeof *out);
    json_t *object = load_object(body, length, known, err);
    if (object == NULL)
        return err ? err->code : API_E_BAD_JSON;
    api_code rc = read_string(object, "$", "onto", true, "must be the target clip's id (a string)",
                              out->onto, sizeof out->onto, err);
    if (!rc)
        rc = read_string(object, "$", "id", true, "must be the new clip's id (a string)", out->id,
                         sizeof out->id, err);
    json_decref(object);
    return rc;
}

/* ======================================================================
 * stream messages
 * ====================================================================== */

static const char *const message_names[MSG_TYPE_COUNT] = {
    [MSG_SUBSCRIBE] = "subscribe", [MSG_IK] = "ik",         [MSG_IK_CLEAR] = "ik_clear",
    [MSG_PAUSE] = "pause",         [MSG_RESUME] = "resume", [MSG_SEEK] = "seek",
    [MSG_SPEED] = "speed",         [MSG_PING] = "ping",     [MSG_VMC] = "vmc",
};

const char *api_message_type_name(api_message_type type)
{
    return (unsigned)type < MSG_TYPE_COUNT ? message_names[type] : "unknown";
}

static api_code read_subscribe(json_t *m, subscribe_request *s, api_error *err)
{
    static const char *const known[] = {"type", "clip",   "fps",    "speed",         "from",
                                        "loop", "live",   "format", "binary_version", NULL};
    *s = (subscribe_request){.speed = 1.0, .loop = true, .binary_version = 2};
    api_code rc = only_known(m, "$", known, err);
    if (!rc)
        rc = read_string(m, "$", "clip", true, "must be a clip id from the hello message", s->clip,
                         sizeof s->clip, err);
    if (!rc)
        rc = read_number(m, "$", "fps", 0.1, 240, "must be a number from 0.1 to 240", &s->fps,
                         &s->has_fps, err);
    if (!rc)
        rc = read_number(m, "$", "speed", -16, 16, "must be a number in [-16, 16]", &s->speed,
                         NULL, err);
    if (!rc)
        rc = read_number(m, "$", "from", -1e300, 1e300, "must be a number of seconds", &s->from,
                         NULL, err);
    if (!rc)
        rc = read_bool(m, "$", "loop", &s->loop, err);
    if (!rc)
        rc = read_bool(m, "$", "live", &s->live, err);
    json_t *format = json_object_get(m, "format");
    if (!rc && format) {
        const char *name = json_string_value(format);
        if (name && strcmp(name, "binary") == 0)
            s->binary = true;
        else if (!(name && strcmp(name, "json") == 0))
            rc = bad(err, "$.format", "must be \"json\" or \"binary\"");
    }
    long long version = 2;
    bool has_version = false;
    if (!rc)
        rc = read_integer(m, "$", "binary_version", 1, 2, "must be 1 or 2", &version, &has_version,
                          err);
    if (!rc && has_version && !s->binary)
        rc = bad(err, "$.binary_version", "applies to \"format\": \"binary\" only");
    s->binary_version = (int)version;
    return rc;
}

static api_code read_seek(json_t *m, seek_request *s, api_error *err)
{
    static const char *const known[] = {"type", "t", "frame", NULL};
    *s = (seek_request){0};
    api_code rc = only_known(m, "$", known, err);
    bool has_t = false;
    if (!rc)
        rc = read_integer(m, "$", "frame", INT_MIN, INT_MAX,
                          "must be a whole frame number (placed like a time: wrapped or clamped)",
                          &s->frame, &s->by_frame, err);
    if (!rc)
        rc = read_number(m, "$", "t", -1e300, 1e300, "must be a finite number of seconds", &s->t,
                         &has_t, err);
    if (!rc && has_t == s->by_frame)
        rc = bad(err, "$", "seek needs \"t\": seconds, or \"frame\": a frame number (one of them)");
    return rc;
}

static api_code read_vmc(json_t *m, vmc_request *v, api_error *err)
{
    static const char *const known[] = {"type", "to", "metres_per_unit", NULL};
    *v = (vmc_request){0};
    api_code rc = only_known(m, "$", known, err);
    json_t *to = json_object_get(m, "to");
    if (!rc && json_is_null(to)) {
        v->stop = true;
        if (json_object_get(m, "metres_per_unit"))
            rc = bad(err, "$.metres_per_unit", "applies when \"to\" names a destination");
        return rc;
    }
    if (!rc)
        rc = read_string(m, "$", "to", true,
                         "must be \"HOST:PORT\" of a VMC receiver (one of the server's "
                         "vmc_targets), or null to stop",
                         v->to, sizeof v->to, err);
    if (!rc && v->to[0] == '\0')
        rc = bad(err, "$.to", "must be \"HOST:PORT\" of a VMC receiver, or null to stop");
    if (!rc)
        rc = read_number(m, "$", "metres_per_unit", 1e-9, 1000,
                         "must be a number of metres per clip unit in (0, 1000]",
                         &v->metres_per_unit, NULL, err);
    return rc;
}

int api_decode_message(const char *text, size_t length, api_message *out, api_error *err)
{
    memset(out, 0, sizeof *out);
    json_t *m = load_object(text, length, NULL, err);
    if (m == NULL)
        return err ? err->code : API_E_BAD_JSON;
    api_code rc = API_OK;
    const char *type = json_string_value(json_object_get(m, "type"));
    int found = -1;
    for (int i = 0; type && i < MSG_TYPE_COUNT; i++)
        if (strcmp(type, message_names[i]) == 0)
            found = i;
    if (type == NULL) {
        rc = bad(err, "$.type", "a message is a JSON object with a string \"type\"");
    } else if (found < 0) {
        rc = api_fail(err, API_E_BAD_ARGUMENT, "$.type: unknown message type '%.32s'", type);
    } else {
        out->type = (api_message_type)found;
        static const char *const type_only[] = {"type", NULL};
        static const char *const ik_known[] = {"type", IK_GOAL_FIELDS, NULL};
        static const char *const speed_known[] = {"type", "value", NULL};
        switch (out->type) {
        case MSG_SUBSCRIBE:
            rc = read_subscribe(m, &out->as.subscribe, err);
            break;
        case MSG_IK: {
            json_t *values[1 + G_COUNT] = {0};
            rc = collect_fields(m, "$", ik_known, values, err);
            if (!rc)
                rc = read_goal(values + 1, &out->as.ik, err);
            break;
        }
        case MSG_SEEK:
            rc = read_seek(m, &out->as.seek, err);
            break;
        case MSG_VMC:
            rc = read_vmc(m, &out->as.vmc, err);
            break;
        case MSG_SPEED: {
            bool present = false;
            rc = only_known(m, "$", speed_known, err);
            if (!rc)
                rc = read_number(m, "$", "value", -16, 16, "must be a number in [-16, 16]",
                                 &out->as.speed, &present, err);
            if (!rc && !present)
                rc = bad(err, "$.value", "speed needs \"value\" in [-16, 16]");
            break;
        }
        default:
            rc = only_known(m, "$", type_only, err);
            break;
        }
    }
    json_decref(m);
    return rc;
}
