/* ik_options.c - IK solver options from a JSON object. */
#include "api/ik_options.h"

#include <math.h>
#include <stdio.h>

int api_json_point(json_t *value, double point[3])
{
    if (!json_is_array(value) || json_array_size(value) != 3)
        return -1;
    for (int i = 0; i < 3; i++) {
        json_t *v = json_array_get(value, (size_t)i);
        if (!json_is_number(v) || !isfinite(json_number_value(v)))
            return -1;
        point[i] = json_number_value(v);
    }
    return 0;
}

/* A present field that must be a positive finite number. */
static int positive(json_t *object, const char *key, double *out)
{
    json_t *v = json_object_get(object, key);
    if (v == NULL)
        return 0;
    if (!json_is_number(v) || !(json_number_value(v) > 0) || !isfinite(json_number_value(v)))
        return -1;
    *out = json_number_value(v);
    return 0;
}

int api_ik_options_read(json_t *object, ik_options *options, char *message, size_t size)
{
    json_t *solver = json_object_get(object, "solver");
    if (solver) {
        int id = json_is_string(solver) ? ik_solver_parse(json_string_value(solver)) : -1;
        if (id < 0) {
            snprintf(message, size, "'solver' must be one of ccd, fabrik, dls, two_bone");
            return -1;
        }
        options->solver = (ik_solver)id;
    }
    json_t *iterations = json_object_get(object, "iterations");
    if (iterations) {
        if (!json_is_integer(iterations) || json_integer_value(iterations) < 1 ||
            json_integer_value(iterations) > IK_MAX_ITERATIONS) {
            snprintf(message, size, "'iterations' must be an integer from 1 to %d",
                     IK_MAX_ITERATIONS);
            return -1;
        }
        options->max_iterations = (int)json_integer_value(iterations);
    }
    if (positive(object, "tolerance", &options->tolerance)) {
        snprintf(message, size, "'tolerance' must be a positive number (clip units)");
        return -1;
    }
    if (positive(object, "damping", &options->damping)) {
        snprintf(message, size, "'damping' must be a positive number");
        return -1;
    }
    json_t *pole = json_object_get(object, "pole");
    if (pole) {
        if (api_json_point(pole, options->pole)) {
            snprintf(message, size, "'pole' must be [x, y, z] of finite numbers");
            return -1;
        }
        options->has_pole = true;
    }
    return 0;
}
