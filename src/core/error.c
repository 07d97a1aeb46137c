/* error.c - error recording and the code table. */
#include "error.h"

#include <stdarg.h>
#include <stdio.h>

static const struct {
    int code;
    const char *name;
    int http_status;
} code_table[] = {
    {BVHD_OK, "ok", 200},
    {BVHD_E_SYNTAX, "syntax", 422},
    {BVHD_E_LIMIT, "limit", 413},
    {BVHD_E_NOMEM, "no_memory", 503},
    {BVHD_E_ARGUMENT, "bad_argument", 400},
    {BVHD_E_RANGE, "out_of_range", 404},
    {BVHD_E_NOT_FOUND, "not_found", 404},
    {BVHD_E_IO, "io", 500},
    {BVHD_E_INTERNAL, "internal", 500},
};

int bvhd_error_set(bvhd_error *err, int code, int line, int column,
                   const char *format, ...)
{
    if (err == NULL || err->code != BVHD_OK)
        return code;
    err->code = code;
    err->line = line;
    err->column = column;
    va_list args;
    va_start(args, format);
    vsnprintf(err->message, sizeof err->message, format, args);
    va_end(args);
    return code;
}

const char *bvhd_code_name(int code)
{
    for (size_t i = 0; i < sizeof code_table / sizeof code_table[0]; i++)
        if (code_table[i].code == code)
            return code_table[i].name;
    return "unknown";
}

int bvhd_code_http_status(int code)
{
    for (size_t i = 0; i < sizeof code_table / sizeof code_table[0]; i++)
        if (code_table[i].code == code)
            return code_table[i].http_status;
    return 500;
}
