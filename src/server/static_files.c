/* static_files.c - path checks, MIME table, ETags. */
#include "server/static_files.h"

#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static const struct {
    const char *extension;
    const char *mime_type;
} mime_table[] = {
    {".html", "text/html; charset=utf-8"},
    {".js", "text/javascript; charset=utf-8"},
    {".mjs", "text/javascript; charset=utf-8"},
    {".css", "text/css; charset=utf-8"},
    {".json", "application/json"},
    {".svg", "image/svg+xml"},
    {".png", "image/png"},
    {".jpg", "image/jpeg"},
    {".ico", "image/x-icon"},
    {".txt", "text/plain; charset=utf-8"},
    {".md", "text/plain; charset=utf-8"},
    {".bvh", "text/plain; charset=utf-8"},
    {".wasm", "application/wasm"},
};

const char *static_mime_type(const char *path)
{
    const char *dot = strrchr(path, '.');
    const char *slash = strrchr(path, '/');
    if (dot && (!slash || dot > slash))
        for (size_t i = 0; i < sizeof mime_table / sizeof mime_table[0]; i++)
            if (strcmp(dot, mime_table[i].extension) == 0)
                return mime_table[i].mime_type;
    return "application/octet-stream";
}

/* Every segment of the path is a plain name. */
static int path_is_clean(const char *url_path)
{
    if (url_path[0] != '/')
        return 0;
    const char *p = url_path + 1;
    while (*p) {
        const char *end = strchr(p, '/');
        size_t n = end ? (size_t)(end - p) : strlen(p);
        if ((n == 1 && p[0] == '.') || (n == 2 && p[0] == '.' && p[1] == '.'))
            return 0;
        if (n == 0 && end) /* "//" */
            return 0;
        for (size_t i = 0; i < n; i++)
            if (p[i] == '\\' || (unsigned char)p[i] < 0x20 || (unsigned char)p[i] == 0x7f)
                return 0;
        if (!end)
            break;
        p = end + 1;
    }
    return 1;
}

int static_open(const char *root_real, const char *url_path, static_file *out)
{
    if (!path_is_clean(url_path))
        return -1;
    char joined[PATH_MAX];
    int n = snprintf(joined, sizeof joined, "%s%s", root_real, url_path);
    if (n < 0 || (size_t)n >= sizeof joined)
        return -1;
    char real[PATH_MAX];
    if (realpath(joined, real) == NULL)
        return -1;
    size_t root_length = strlen(root_real);
    if (strncmp(real, root_real, root_length) != 0 ||
        (real[root_length] != '/' && real[root_length] != '\0'))
        return -1;
    struct stat st;
    if (stat(real, &st))
        return -1;
    if (S_ISDIR(st.st_mode)) {
        size_t length = strlen(real);
        if (length + sizeof "/index.html" > sizeof real)
            return -1;
        strcpy(real + length, "/index.html");
        char resolved[PATH_MAX];
        if (realpath(real, resolved) == NULL || strncmp(resolved, root_real, root_length) != 0 ||
            (resolved[root_length] != '/'))
            return -1;
        strcpy(real, resolved);
        if (stat(real, &st))
            return -1;
    }
    if (!S_ISREG(st.st_mode))
        return -1;
    int fd = open(real, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return -1;
    out->fd = fd;
    out->size = st.st_size;
    out->mtime = st.st_mtime;
    out->mime_type = static_mime_type(real);
    snprintf(out->etag, sizeof out->etag, "\"%llx-%llx\"", (unsigned long long)st.st_size,
             (unsigned long long)st.st_mtime);
    return 0;
}
