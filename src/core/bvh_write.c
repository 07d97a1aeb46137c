/* bvh_write.c - a bvh_clip back to BVH text.
 *
 * Layout: tab indentation, LF line endings, one MOTION row per line, every
 * number in the shortest form that reads back to the same double
 * (number_format). Joint names, channel orders and End Sites are kept, so
 * the text parses to the same skeleton and the same channel values.
 */
#include "bvh.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "number.h"

typedef struct {
    char *data;
    size_t length;
    size_t capacity;
    int failed;
} text_buffer;

static void buffer_reserve(text_buffer *b, size_t extra)
{
    if (b->failed || b->length + extra + 1 <= b->capacity)
        return;
    size_t capacity = b->capacity ? b->capacity : 4096;
    while (capacity < b->length + extra + 1)
        capacity *= 2;
    char *grown = realloc(b->data, capacity);
    if (grown == NULL) {
        b->failed = 1;
        return;
    }
    b->data = grown;
    b->capacity = capacity;
}

static void buffer_append(text_buffer *b, const char *text, size_t length)
{
    buffer_reserve(b, length);
    if (b->failed)
        return;
    memcpy(b->data + b->length, text, length);
    b->length += length;
    b->data[b->length] = '\0';
}

static void buffer_puts(text_buffer *b, const char *text)
{
    buffer_append(b, text, strlen(text));
}

static void buffer_indent(text_buffer *b, int depth)
{
    for (int i = 0; i < depth; i++)
        buffer_append(b, "\t", 1);
}

static void buffer_number(text_buffer *b, double value)
{
    char text[40];
    int n = number_format(text, sizeof text, value);
    buffer_append(b, text, (size_t)n);
}

static int joint_depth(const bvh_clip *clip, int j)
{
    int depth = 0;
    for (int p = clip->joints[j].parent; p >= 0; p = clip->joints[p].parent)
        depth++;
    return depth;
}

/* Close the blocks of every open joint that is not an ancestor of `next`
 * (next = -1 closes all). `open` is the chain of open joints, deepest last. */
static void close_blocks(text_buffer *b, const bvh_clip *clip, int *open, int *open_count, int next)
{
    int parent = next >= 0 ? clip->joints[next].parent : -1;
    while (*open_count > 0 && open[*open_count - 1] != parent) {
        (*open_count)--;
        buffer_indent(b, *open_count);
        buffer_puts(b, "}\n");
    }
}

int bvh_write(const bvh_clip *clip, char **text_out, size_t *length_out, bvhd_error *err)
{
    *text_out = NULL;
    text_buffer b = {0};
    int *open = malloc((size_t)(clip->joint_count + 1) * sizeof *open);
    if (open == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    int open_count = 0;
    buffer_puts(&b, "HIERARCHY\n");
    for (int j = 0; j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        close_blocks(&b, clip, open, &open_count, j);
        int depth = joint_depth(clip, j);
        buffer_indent(&b, depth);
        if (joint->end_site) {
            buffer_puts(&b, "End Site\n");
        } else {
            buffer_puts(&b, joint->parent < 0 ? "ROOT " : "JOINT ");
            buffer_puts(&b, joint->name);
            buffer_puts(&b, "\n");
        }
        buffer_indent(&b, depth);
        buffer_puts(&b, "{\n");
        buffer_indent(&b, depth + 1);
        buffer_puts(&b, "OFFSET");
        for (int a = 0; a < 3; a++) {
            buffer_puts(&b, " ");
            buffer_number(&b, joint->offset[a]);
        }
        buffer_puts(&b, "\n");
        if (!joint->end_site) {
            char count[16];
            snprintf(count, sizeof count, "CHANNELS %d", joint->channel_count);
            buffer_indent(&b, depth + 1);
            buffer_puts(&b, count);
            for (int c = 0; c < joint->channel_count; c++) {
                buffer_puts(&b, " ");
                buffer_puts(&b, bvh_channel_name((bvh_channel)joint->channels[c]));
            }
            buffer_puts(&b, "\n");
        }
        open[open_count++] = j;
    }
    close_blocks(&b, clip, open, &open_count, -1);
    free(open);
    char header[96];
    snprintf(header, sizeof header, "MOTION\nFrames: %d\nFrame Time: ", clip->frame_count);
    buffer_puts(&b, header);
    buffer_number(&b, clip->frame_time_s);
    buffer_puts(&b, "\n");
    for (int f = 0; f < clip->frame_count; f++) {
        const double *row = clip->motion + (size_t)f * (size_t)clip->channel_count;
        /* joint by joint, the order the written hierarchy declares them */
        int written = 0;
        for (int j = 0; j < clip->joint_count; j++) {
            const bvh_joint *joint = &clip->joints[j];
            for (int c = 0; c < joint->channel_count; c++) {
                if (written++)
                    buffer_append(&b, " ", 1);
                buffer_number(&b, row[joint->channel_base + c]);
            }
        }
        buffer_append(&b, "\n", 1);
    }
    if (b.failed) {
        free(b.data);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    *text_out = b.data;
    if (length_out)
        *length_out = b.length;
    return 0;
}
