/* bvh_parse.c - BVH text to a bvh_clip.
 *
 * Layers, bottom up: a cursor over the buffer that counts lines (LF, CRLF,
 * lone CR), a tokenizer that yields whitespace-separated words, the
 * HIERARCHY parser (iterative, an explicit depth counter, never recursion,
 * so a hostile 200 000-deep file cannot overflow the stack), and the MOTION
 * reader, which treats the rows as one stream of numbers.
 *
 * Every refusal names the 1-based line it is about. Recoverable oddities
 * (fewer or more rows than "Frames:" says, a partial last row) load and add
 * a warning to the clip.
 *
 * Truncated files: a file cut anywhere before its MOTION header is complete
 * is refused with a message that says "end of file", also when the cut
 * falls inside a word ("CHA", "Ypos", "-", "1e-"): a last word followed by
 * nothing but whitespace that is the start of what the grammar expects
 * there counts as cut, not as a wrong word. In the MOTION rows such a cut
 * value is dropped with the rest of its row, like any other partial row.
 */
#include "bvh.h"

#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bulk.h"
#include "number.h"

/* ======================================================================
 * cursor and tokenizer
 * ====================================================================== */

typedef struct {
    const char *p;
    const char *end;
    int line;
} cursor;

typedef struct {
    const char *text;
    size_t length;
    int line;
} token;

/* ' ', \t, \n, \v, \f, \r (one bit test, number.h) */
static inline int is_space(char c)
{
    return number_is_space_byte((unsigned char)c);
}

/* Skip whitespace, counting LF, CRLF and lone CR as one line break each. */
static inline void skip_space(cursor *cur)
{
    const char *p = cur->p;
    while (p < cur->end && is_space(*p)) {
        if (*p == '\n') {
            cur->line++;
        } else if (*p == '\r') {
            if (p + 1 >= cur->end || p[1] != '\n')
                cur->line++;
        }
        p++;
    }
    cur->p = p;
}

/* Next whitespace-delimited word; length 0 at end of input. The word's
 * end is looked for eight bytes at a time (the first byte below '!'),
 * then confirmed to be whitespace: other control bytes belong to words. */
static token next_token(cursor *cur)
{
    skip_space(cur);
    token t = {cur->p, 0, cur->line};
    const char *p = cur->p, *end = cur->end;
    for (;;) {
        while (end - p >= 8) {
            uint64_t stops = number_low_byte_marks(number_load_eight(p));
            if (stops) {
                p += number_first_marked_byte(stops);
                break;
            }
            p += 8;
        }
        while (p < end && (unsigned char)*p > ' ')
            p++;
        if (p >= end || is_space(*p))
            break;
        p++; /* a control byte inside the word */
    }
    cur->p = p;
    t.length = (size_t)(p - t.text);
    return t;
}

static inline int token_is(const token *t, const char *word)
{
    size_t n = strlen(word);
    /* the first byte settles most comparisons without a call */
    return t->length == n && (n == 0 || t->text[0] == word[0]) && memcmp(t->text, word, n) == 0;
}

/* Whether nothing but whitespace follows `p` up to the end of input. */
static bool only_space_from(const char *p, const char *end)
{
    while (p < end && is_space(*p))
        p++;
    return p == end;
}

/* Whether `t` is the last word of the input and the start of `word` (cut
 * short, or all of it): a file cut inside that word. */
static bool token_is_cut_of(const token *t, const char *word, const char *end)
{
    size_t n = strlen(word);
    return t->length > 0 && t->length <= n && memcmp(t->text, word, t->length) == 0 &&
           only_space_from(t->text + t->length, end);
}

/* Whether `t` is the last word of the input and the start of a number. */
static bool token_is_cut_number(const token *t, const char *end)
{
    return t->length > 0 && number_is_prefix(t->text, t->text + t->length) &&
           only_space_from(t->text + t->length, end);
}

/* Rest of the current line with surrounding blanks removed (joint names may
 * hold spaces and punctuation). Does not consume the line break. */
static token rest_of_line(cursor *cur)
{
    while (cur->p < cur->end && (*cur->p == ' ' || *cur->p == '\t'))
        cur->p++;
    token t = {cur->p, 0, cur->line};
    while (cur->p < cur->end && *cur->p != '\n' && *cur->p != '\r')
        cur->p++;
    const char *e = cur->p;
    while (e > t.text && (e[-1] == ' ' || e[-1] == '\t'))
        e--;
    t.length = (size_t)(e - t.text);
    return t;
}

/* Quote a token for a message: at most 40 bytes, non-printables as '?'. */
static const char *quote(const token *t, char buffer[48])
{
    size_t n = t->length < 40 ? t->length : 40;
    for (size_t i = 0; i < n; i++) {
        unsigned char c = (unsigned char)t->text[i];
        buffer[i] = (c >= 32 && c < 127) ? (char)c : '?';
    }
    if (t->length > 40) {
        memcpy(buffer + n, "...", 3);
        n += 3;
    }
    buffer[n] = '\0';
    return buffer;
}

/* ======================================================================
 * parser state
 * ====================================================================== */

typedef struct {
    cursor cur;
    const bvh_parse_options *options;
    bvhd_error *err;
    bvh_clip *clip;
    int joint_capacity;
} parser;

static int fail(parser *ps, int code, int line, const char *format, const char *arg)
{
    return bvhd_error_set(ps->err, code, line, 0, format, arg);
}

static int fail_token(parser *ps, const token *t, const char *format)
{
    char q[48];
    if (t->length == 0)
        return fail(ps, BVHD_E_SYNTAX, t->line, format, "end of file");
    char buffer[64];
    buffer[0] = '\'';
    size_t n = strlen(quote(t, q));
    memcpy(buffer + 1, q, n);
    buffer[n + 1] = '\'';
    buffer[n + 2] = '\0';
    return fail(ps, BVHD_E_SYNTAX, t->line, format, buffer);
}

/* Like fail_token, for a last word the file was cut in: its %s becomes
 * "end of file after 'CHA'". */
static int fail_cut_token(parser *ps, const token *t, const char *format)
{
    char q[48];
    char buffer[80];
    snprintf(buffer, sizeof buffer, "end of file after '%s'", quote(t, q));
    return fail(ps, BVHD_E_SYNTAX, t->line, format, buffer);
}

static int expect_word(parser *ps, const char *word)
{
    token t = next_token(&ps->cur);
    if (token_is(&t, word))
        return 0;
    char format[64];
    snprintf(format, sizeof format, "expected '%s', found %%s", word);
    if (token_is_cut_of(&t, word, ps->cur.end))
        return fail_cut_token(ps, &t, format);
    return fail_token(ps, &t, format);
}

static int read_number(parser *ps, double *value, const char *what)
{
    /* the common short form, read in place: it ends where its word does */
    skip_space(&ps->cur);
    const char *stop = number_parse_short(ps->cur.p, ps->cur.end, value);
    if (stop != NULL) {
        ps->cur.p = stop;
        return 0;
    }
    token t = next_token(&ps->cur);
    const char *after = t.length ? number_parse(t.text, t.text + t.length, value) : NULL;
    if (after != t.text + t.length || t.length == 0) {
        char format[80];
        snprintf(format, sizeof format, "expected a number for %s, found %%s", what);
        if (token_is_cut_number(&t, ps->cur.end))
            return fail_cut_token(ps, &t, format);
        return fail_token(ps, &t, format);
    }
    if (!isfinite(*value)) {
        char format[80];
        snprintf(format, sizeof format, "%s %%s is not a finite number", what);
        return fail_token(ps, &t, format);
    }
    return 0;
}

/* ======================================================================
 * HIERARCHY
 * ====================================================================== */

/* Replace every byte that is not part of well-formed UTF-8 with '?', so
 * names are always valid JSON strings. Returns how many were replaced. */
static int sanitize_utf8(unsigned char *s, size_t length)
{
    int replaced = 0;
    size_t i = 0;
    while (i < length) {
        unsigned char c = s[i];
        size_t need = c < 0x80 ? 0 : (c & 0xE0) == 0xC0 ? 1 : (c & 0xF0) == 0xE0 ? 2
                    : (c & 0xF8) == 0xF0 ? 3 : 99;
        int ok = need != 99 && c != 0xC0 && c != 0xC1 && c <= 0xF4;
        for (size_t k = 1; ok && k <= need; k++)
            ok = i + k < length && (s[i + k] & 0xC0) == 0x80;
        if (c < 0x20 && c != '\t')
            ok = 0;
        if (!ok) {
            s[i] = '?';
            replaced++;
            i++;
        } else {
            i += need + 1;
        }
    }
    return replaced;
}

static int add_joint(parser *ps, const token *name, int parent, bool end_site, int line)
{
    bvh_clip *clip = ps->clip;
    int limit = ps->options->max_joints;
    if (clip->joint_count >= limit) {
        char text[32];
        snprintf(text, sizeof text, "%d", limit);
        return fail(ps, BVHD_E_LIMIT, line, "more than %s joints (the configured limit)", text);
    }
    if (clip->joint_count == ps->joint_capacity) {
        int capacity = ps->joint_capacity ? ps->joint_capacity * 2 : 32;
        if (capacity > limit)
            capacity = limit;
        bvh_joint *grown = realloc(clip->joints, (size_t)capacity * sizeof *grown);
        if (grown == NULL)
            return fail(ps, BVHD_E_NOMEM, line, "%s", "out of memory");
        clip->joints = grown;
        ps->joint_capacity = capacity;
    }
    bvh_joint *joint = &clip->joints[clip->joint_count];
    memset(joint, 0, sizeof *joint);
    joint->parent = parent;
    joint->end_site = end_site;
    joint->channel_base = clip->channel_count;
    joint->name = malloc(name->length + 1);
    if (joint->name == NULL)
        return fail(ps, BVHD_E_NOMEM, line, "%s", "out of memory");
    memcpy(joint->name, name->text, name->length);
    joint->name[name->length] = '\0';
    clip->joint_count++;
    if (sanitize_utf8((unsigned char *)joint->name, name->length))
        bvh_clip_add_warning(clip, "line %d: joint name is not UTF-8; bad bytes read as '?'", line);
    return 0;
}

static int channel_from_token(const token *t)
{
    static const char *const names[6] = {
        "Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation",
    };
    for (int i = 0; i < 6; i++)
        if (token_is(t, names[i]))
            return i;
    return -1;
}

static int parse_channels(parser *ps, bvh_joint *joint, int line)
{
    token count_token = next_token(&ps->cur);
    long long count;
    const char *after = count_token.length
        ? number_parse_count(count_token.text, count_token.text + count_token.length, &count)
        : NULL;
    if (after != count_token.text + count_token.length || count_token.length == 0)
        return fail_token(ps, &count_token, "expected a channel count, found %s");
    if (count > BVH_MAX_JOINT_CHANNELS)
        return fail_token(ps, &count_token, "channel count %s is more than 6");
    int seen = 0;
    for (int i = 0; i < (int)count; i++) {
        cursor before = ps->cur;
        token t = next_token(&ps->cur);
        int channel = channel_from_token(&t);
        bool cut_name = false;
        for (int c = 0; c < 6 && channel < 0 && !cut_name; c++)
            cut_name = token_is_cut_of(&t, bvh_channel_name((bvh_channel)c), ps->cur.end);
        if (channel < 0 && (t.length == 0 || cut_name)) {
            char text[96];
            snprintf(text, sizeof text, "unexpected end of file in a CHANNELS list "
                     "(%lld channels declared, %d listed)", count, i);
            return fail(ps, BVHD_E_SYNTAX, t.line, "%s", text);
        }
        if (channel < 0) {
            /* a structural word here means the list is shorter than declared */
            if (t.length == 0 || token_is(&t, "JOINT") || token_is(&t, "End") ||
                token_is(&t, "}") || token_is(&t, "{") || token_is(&t, "OFFSET") ||
                token_is(&t, "MOTION") || t.line != line) {
                ps->cur = before;
                char text[64];
                snprintf(text, sizeof text, "%lld channels declared, %d listed", count, i);
                return fail(ps, BVHD_E_SYNTAX, line, "%s", text);
            }
            return fail_token(ps, &t, "unknown channel name %s");
        }
        if (seen & (1 << channel))
            return fail_token(ps, &t, "channel %s listed twice");
        seen |= 1 << channel;
        joint->channels[i] = (unsigned char)channel;
    }
    /* more names on the line than declared */
    cursor peek = ps->cur;
    token extra = next_token(&peek);
    if (extra.length && extra.line == line && channel_from_token(&extra) >= 0) {
        char text[64];
        snprintf(text, sizeof text, "%lld channels declared, more listed", count);
        return fail(ps, BVHD_E_SYNTAX, line, "%s", text);
    }
    joint->channel_count = (int)count;
    joint->channel_base = ps->clip->channel_count;
    ps->clip->channel_count += (int)count;
    return 0;
}

/* Body of a joint after its "{": OFFSET, CHANNELS, children, "}" are all
 * handled by the loop in parse_hierarchy; this only tracks what one joint
 * has seen. */
typedef struct {
    int joint;
    bool has_offset;
    bool has_channels;
    bool is_end_site;
    int open_line;
} frame_state;

/* "inside joint 'Hips'", "inside the End Site of joint 'Spine'", or ""
 * at top level: where a cut hierarchy ended, for its message. */
static const char *describe_open(const parser *ps, const frame_state *stack, int depth,
                                 char *buffer, size_t size)
{
    if (depth == 0) {
        buffer[0] = '\0';
        return buffer;
    }
    const bvh_joint *joint = &ps->clip->joints[stack[depth - 1].joint];
    if (joint->end_site)
        snprintf(buffer, size, " inside the End Site of joint '%.64s'",
                 ps->clip->joints[joint->parent].name);
    else
        snprintf(buffer, size, " inside joint '%.64s'", joint->name);
    return buffer;
}

/* The words a hierarchy line may start with. */
static const char *const HIERARCHY_WORDS[] = {"ROOT", "JOINT", "End", "OFFSET", "CHANNELS",
                                              "MOTION"};

static int parse_hierarchy(parser *ps)
{
    if (expect_word(ps, "HIERARCHY"))
        return ps->err ? ps->err->code : BVHD_E_SYNTAX;
    int max_depth = ps->options->max_depth;
    frame_state *stack = malloc((size_t)(max_depth + 1) * sizeof *stack);
    if (stack == NULL)
        return fail(ps, BVHD_E_NOMEM, ps->cur.line, "%s", "out of memory");
    int depth = 0;
    int rc = 0;
    for (;;) {
        token t = next_token(&ps->cur);
        if (t.length == 0) {
            if (depth > 0) {
                char text[160];
                const bvh_joint *open_joint = &ps->clip->joints[stack[depth - 1].joint];
                snprintf(text, sizeof text, "end of file inside a joint: missing '}' for %.64s opened "
                         "at line %d", open_joint->end_site ? "an End Site" : open_joint->name,
                         stack[depth - 1].open_line);
                rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", text);
            }
            else
                rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", "expected MOTION, found end of file");
            break;
        }
        bool is_root = token_is(&t, "ROOT");
        bool is_joint = token_is(&t, "JOINT");
        bool is_end = token_is(&t, "End");
        if (is_root || is_joint || is_end) {
            if (is_root && depth > 0) {
                rc = fail_token(ps, &t, "%s inside a joint (ROOT only at top level)");
                break;
            }
            if (depth > 0 && stack[depth - 1].is_end_site) {
                rc = fail_token(ps, &t, "%s inside an End Site");
                break;
            }
            if (is_end && depth == 0) {
                rc = fail_token(ps, &t, "%s Site at top level");
                break;
            }
            if (depth >= max_depth) {
                char text[32];
                snprintf(text, sizeof text, "%d", max_depth);
                rc = fail(ps, BVHD_E_LIMIT, t.line,
                          "joints nested deeper than %s levels (the configured limit)", text);
                break;
            }
            token name;
            if (is_end) {
                token site = next_token(&ps->cur);
                if (!token_is(&site, "Site")) {
                    rc = token_is_cut_of(&site, "Site", ps->cur.end)
                        ? fail_cut_token(ps, &site, "expected 'Site' after 'End', found %s")
                        : fail_token(ps, &site, "expected 'Site' after 'End', found %s");
                    break;
                }
                name = (token){"", 0, t.line}; /* named after the parent later */
            } else {
                name = rest_of_line(&ps->cur);
                if (name.length == 0 && only_space_from(ps->cur.p, ps->cur.end)) {
                    char text[64];
                    snprintf(text, sizeof text, "unexpected end of file after '%s' "
                             "(expected a joint name)", is_root ? "ROOT" : "JOINT");
                    rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", text);
                    break;
                }
                if (name.length == 0 || (name.length == 1 && name.text[0] == '{')) {
                    rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", "joint without a name");
                    break;
                }
            }
            /* "JOINT name {" on one line: the brace is not part of the name */
            bool brace_on_name_line = false;
            if (!is_end && name.length >= 2 && name.text[name.length - 1] == '{' &&
                (name.text[name.length - 2] == ' ' || name.text[name.length - 2] == '\t')) {
                brace_on_name_line = true;
                name.length -= 1;
                while (name.length && (name.text[name.length - 1] == ' ' ||
                                       name.text[name.length - 1] == '\t'))
                    name.length--;
            }
            int parent = depth > 0 ? stack[depth - 1].joint : -1;
            rc = add_joint(ps, &name, parent, is_end, t.line);
            if (rc)
                break;
            token brace = brace_on_name_line ? (token){"{", 1, t.line} : next_token(&ps->cur);
            if (!token_is(&brace, "{")) {
                rc = fail_token(ps, &brace, "expected '{', found %s");
                break;
            }
            stack[depth] = (frame_state){ps->clip->joint_count - 1, false, false, is_end, brace.line};
            depth++;
        } else if (token_is(&t, "OFFSET")) {
            if (depth == 0) {
                rc = fail_token(ps, &t, "%s outside a joint");
                break;
            }
            frame_state *fs = &stack[depth - 1];
            if (fs->has_offset) {
                rc = fail_token(ps, &t, "second %s in one joint");
                break;
            }
            bvh_joint *joint = &ps->clip->joints[fs->joint];
            for (int i = 0; i < 3 && rc == 0; i++)
                rc = read_number(ps, &joint->offset[i], "OFFSET");
            if (rc)
                break;
            fs->has_offset = true;
        } else if (token_is(&t, "CHANNELS")) {
            if (depth == 0) {
                rc = fail_token(ps, &t, "%s outside a joint");
                break;
            }
            frame_state *fs = &stack[depth - 1];
            if (fs->has_channels) {
                rc = fail_token(ps, &t, "second %s in one joint");
                break;
            }
            rc = parse_channels(ps, &ps->clip->joints[fs->joint], t.line);
            if (rc)
                break;
            if (fs->is_end_site && ps->clip->joints[fs->joint].channel_count > 0) {
                rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", "an End Site cannot have channels");
                break;
            }
            fs->has_channels = true;
        } else if (token_is(&t, "}")) {
            if (depth == 0) {
                rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", "'}' without a matching '{'");
                break;
            }
            if (!stack[depth - 1].has_offset) {
                rc = fail(ps, BVHD_E_SYNTAX, t.line, "joint '%s' has no OFFSET",
                          ps->clip->joints[stack[depth - 1].joint].name[0]
                              ? ps->clip->joints[stack[depth - 1].joint].name
                              : "End Site");
                break;
            }
            depth--;
        } else if (token_is(&t, "MOTION")) {
            if (depth > 0) {
                rc = fail(ps, BVHD_E_SYNTAX, t.line, "MOTION inside a joint: missing '}' for '%s'",
                          ps->clip->joints[stack[depth - 1].joint].name);
                break;
            }
            if (ps->clip->joint_count == 0) {
                rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", "HIERARCHY has no joints");
                break;
            }
            break;
        } else if (token_is(&t, "{")) {
            rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", "'{' without a joint");
            break;
        } else {
            bool cut = false;
            for (size_t w = 0; w < sizeof HIERARCHY_WORDS / sizeof *HIERARCHY_WORDS; w++)
                cut |= token_is_cut_of(&t, HIERARCHY_WORDS[w], ps->cur.end);
            if (cut) {
                char q[48], where[112], text[256];
                snprintf(text, sizeof text, "unexpected end of file after '%s'%s (expected %s)",
                         quote(&t, q), describe_open(ps, stack, depth, where, sizeof where),
                         depth == 0 ? "ROOT, JOINT or MOTION"
                         : stack[depth - 1].is_end_site ? "OFFSET or '}'"
                         : "OFFSET, CHANNELS, JOINT, End Site or '}'");
                rc = fail(ps, BVHD_E_SYNTAX, t.line, "%s", text);
                break;
            }
            rc = fail_token(ps, &t, depth == 0 ? "unexpected %s (expected ROOT, JOINT or MOTION)"
                                               : "unexpected %s in a joint");
            break;
        }
    }
    free(stack);
    return rc;
}

/* End Sites get "<parent>_end", made unique with a numeric suffix. */
static int name_end_sites(parser *ps)
{
    bvh_clip *clip = ps->clip;
    for (int i = 0; i < clip->joint_count; i++) {
        bvh_joint *joint = &clip->joints[i];
        if (!joint->end_site)
            continue;
        const char *parent_name = clip->joints[joint->parent].name;
        size_t base_length = strlen(parent_name) + 4;
        char *name = malloc(base_length + 16);
        if (name == NULL)
            return fail(ps, BVHD_E_NOMEM, 0, "%s", "out of memory");
        snprintf(name, base_length + 16, "%s_end", parent_name);
        for (int suffix = 2; bvh_find_joint(clip, name) >= 0; suffix++)
            snprintf(name, base_length + 16, "%s_end%d", parent_name, suffix);
        free(joint->name);
        joint->name = name;
    }
    return 0;
}

/* ======================================================================
 * MOTION
 * ====================================================================== */

static int parse_motion_header(parser *ps, long long *declared_frames, int *frames_line)
{
    const char *end = ps->cur.end;
    token t = next_token(&ps->cur);
    *frames_line = t.line;
    if (token_is(&t, "Frames")) {
        if (expect_word(ps, ":"))
            return ps->err->code;
    } else if (!token_is(&t, "Frames:")) {
        if (token_is_cut_of(&t, "Frames:", end))
            return fail_cut_token(ps, &t, "expected 'Frames:', found %s");
        return fail_token(ps, &t, "expected 'Frames:', found %s");
    }
    token count = next_token(&ps->cur);
    if (count.length == 0)
        return fail(ps, BVHD_E_SYNTAX, count.line, "%s",
                    "unexpected end of file after 'Frames:' (expected the frame count)");
    const char *after = number_parse_count(count.text, count.text + count.length, declared_frames);
    if (after != count.text + count.length)
        return fail_token(ps, &count, "Frames: %s is not a non-negative whole number");
    t = next_token(&ps->cur);
    if (!token_is(&t, "Frame")) {
        if (token_is_cut_of(&t, "Frame", end))
            return fail_cut_token(ps, &t, "expected 'Frame Time:', found %s");
        return fail_token(ps, &t, "expected 'Frame Time:', found %s");
    }
    t = next_token(&ps->cur);
    if (token_is(&t, "Time")) {
        if (expect_word(ps, ":"))
            return ps->err->code;
    } else if (!token_is(&t, "Time:")) {
        if (token_is_cut_of(&t, "Time:", end))
            return fail_cut_token(ps, &t, "expected 'Frame Time:', found %s");
        return fail_token(ps, &t, "expected 'Frame Time:', found %s");
    }
    token ft = next_token(&ps->cur);
    if (ft.length == 0)
        return fail(ps, BVHD_E_SYNTAX, ft.line, "%s",
                    "unexpected end of file after 'Frame Time:' (expected a positive number)");
    double frame_time;
    after = number_parse(ft.text, ft.text + ft.length, &frame_time);
    bool parsed = after == ft.text + ft.length;
    /* "0", "0.", "-" as the last word: the value was cut before its first
     * significant digit (with MOTION rows after it, it is simply wrong) */
    if (token_is_cut_number(&ft, end) && !(parsed && isfinite(frame_time) && frame_time > 0.0))
        return fail_cut_token(ps, &ft, "Frame Time: found %s (expected a positive number)");
    if (!parsed)
        return fail_token(ps, &ft, "Frame Time %s is not a number");
    if (!(isfinite(frame_time) && frame_time > 0.0))
        return fail_token(ps, &ft, "Frame Time %s is not a positive finite number");
    ps->clip->frame_time_s = frame_time;
    return 0;
}

/* The line `at` is on, counting from `from` (on line `line`) with the
 * rules of skip_space: LF, CRLF and a lone CR are one break each. */
static int motion_line(const char *from, int line, const char *at, const char *end)
{
    for (const char *c = from; c < at; c++)
        if (*c == '\n' || (*c == '\r' && (c + 1 >= end || c[1] != '\n')))
            line++;
    return line;
}

/* Bytes one frame of the clip keeps: its MOTION row (the clip stores
 * nothing else per frame; local poses are derived when asked for). Zero
 * for a skeleton without channels. */
static size_t bytes_per_frame(const bvh_clip *clip)
{
    return (size_t)clip->channel_count * sizeof(double);
}

static int parse_motion(parser *ps)
{
    bvh_clip *clip = ps->clip;
    long long declared;
    int frames_line;
    int rc = parse_motion_header(ps, &declared, &frames_line);
    if (rc)
        return rc;
    size_t per_frame = bytes_per_frame(clip);
    size_t limit = ps->options->max_motion_bytes;
    if (per_frame > 0 && declared > 0 && (unsigned long long)declared > limit / per_frame) {
        char text[96];
        snprintf(text, sizeof text, "Frames: %lld needs more than %zu MiB (the configured limit)",
                 declared, limit >> 20);
        return fail(ps, BVHD_E_LIMIT, frames_line, "%s", text);
    }
    size_t channels = (size_t)clip->channel_count;
    if (channels == 0) {
        /* no channel anywhere: rows are empty, take the declared count */
        skip_space(&ps->cur);
        if (ps->cur.p < ps->cur.end) {
            token t = next_token(&ps->cur);
            return fail_token(ps, &t, "value %s but the skeleton has no channels");
        }
        /* rows without values cannot be counted: a skeleton without
         * channels has one pose, whatever Frames: says */
        clip->frame_count = declared > 0 ? 1 : 0;
        clip->motion = malloc(sizeof *clip->motion); /* an empty row still has an address */
        if (clip->motion == NULL)
            return fail(ps, BVHD_E_NOMEM, frames_line, "%s", "out of memory");
        if (declared > 1)
            bvh_clip_add_warning(clip, "line %d: the skeleton has no channels; Frames: %lld read as "
                                       "one pose", frames_line, declared);
        return 0;
    }
    /* Never trust the declared count for allocation: each value needs at
     * least two bytes of text, so the input bounds what can be there. */
    size_t remaining = (size_t)(ps->cur.end - ps->cur.p);
    size_t capacity = (size_t)declared * channels;
    size_t bound = remaining / 2 + 1;
    if (capacity > bound)
        capacity = bound;
    if (capacity < channels)
        capacity = channels;
    double *values = bulk_alloc(capacity * sizeof *values);
    if (values == NULL)
        return fail(ps, BVHD_E_NOMEM, frames_line, "%s", "out of memory");
    size_t count = 0;
    bool cut_value = false; /* the input ends inside a value */
    const char *cut_at = NULL; /* where that value starts */
    size_t max_values = (limit / per_frame) * channels;
    const char *p = ps->cur.p, *end = ps->cur.end;
    /* Lines are not counted per value: a message that needs one counts
     * the line breaks from the start of the rows (motion_line). */
    const char *rows_start = p;
    int rows_line = ps->cur.line;
    for (;;) {
        /* every whitespace byte is at most ' ' and a value starts above
         * it, so one compare ends the skip on the common path */
        while (p < end && number_is_space_byte((unsigned char)*p))
            p++;
        if (p >= end)
            break;
        double v;
        const char *after = number_parse_short(p, end, &v);
        if (after == NULL) {
            after = number_parse(p, end, &v);
            if (after == NULL || (after < end && !number_is_space_byte((unsigned char)*after))) {
                token t = {p, 0, motion_line(rows_start, rows_line, p, end)};
                while (t.text + t.length < end && !is_space(t.text[t.length]))
                    t.length++;
                if (token_is_cut_number(&t, end)) {
                    /* "-", ".", "1e-" as the last word: a value cut short, so
                     * its row is partial whatever the count */
                    cut_value = true;
                    cut_at = p;
                    p = end;
                    break;
                }
                free(values);
                return fail_token(ps, &t, "motion value %s is not a number");
            }
            if (!isfinite(v)) {
                token t = {p, (size_t)(after - p), motion_line(rows_start, rows_line, p, end)};
                free(values);
                return fail_token(ps, &t, "motion value %s is not finite");
            }
        }
        if (count == capacity) {
            if (count >= max_values) {
                free(values);
                return fail(ps, BVHD_E_LIMIT, motion_line(rows_start, rows_line, p, end), "%s",
                            "MOTION data past the configured memory limit");
            }
            size_t grown_capacity = capacity * 2;
            double *grown = realloc(values, grown_capacity * sizeof *grown);
            if (grown == NULL) {
                free(values);
                return fail(ps, BVHD_E_NOMEM, motion_line(rows_start, rows_line, p, end), "%s",
                            "out of memory");
            }
            values = grown;
            capacity = grown_capacity;
        }
        values[count++] = v;
        p = after;
    }
    ps->cur.p = p;
    size_t rows = count / channels;
    size_t partial = count % channels;
    if (rows > (size_t)INT_MAX) {
        free(values);
        return fail(ps, BVHD_E_LIMIT, motion_line(rows_start, rows_line, p, end), "%s",
                    "too many frames");
    }
    /* no slack kept: a Frames: count above the rows, or a realloc that
     * doubled for one extra row, would otherwise stay allocated for the
     * clip's lifetime (shrinking in place, never a copy) */
    if (rows * channels < capacity) {
        double *fitted = realloc(values, (rows ? rows * channels : 1) * sizeof *values);
        if (fitted)
            values = fitted;
    }
    clip->motion = values;
    clip->frame_count = (int)rows;
    if (partial || cut_value)
        bvh_clip_add_warning(clip, "line %d: partial last frame (%zu of %zu values) dropped",
                             motion_line(rows_start, rows_line, cut_value ? cut_at : p, end),
                             partial, channels);
    if ((long long)rows != declared)
        bvh_clip_add_warning(clip, "line %d: Frames: declares %lld frames, %zu complete frames loaded",
                             frames_line, declared, rows);
    return 0;
}

/* ======================================================================
 * entry point
 * ====================================================================== */

int bvh_parse(const char *text, size_t length, const bvh_parse_options *options,
              bvh_clip **clip_out, bvhd_error *err)
{
    *clip_out = NULL;
    bvh_parse_options resolved = {0};
    if (options)
        resolved = *options;
    if (resolved.max_joints <= 0)
        resolved.max_joints = BVH_DEFAULT_MAX_JOINTS;
    if (resolved.max_depth <= 0)
        resolved.max_depth = BVH_DEFAULT_MAX_DEPTH;
    if (resolved.max_motion_bytes == 0)
        resolved.max_motion_bytes = (size_t)1 << 30;

    bvhd_error local_error = {0};
    if (err == NULL)
        err = &local_error;
    parser ps = {
        .cur = {text, text + length, 1},
        .options = &resolved,
        .err = err,
        .clip = calloc(1, sizeof(bvh_clip)),
    };
    if (ps.clip == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    /* skip a UTF-8 byte order mark */
    if (length >= 3 && memcmp(text, "\xEF\xBB\xBF", 3) == 0)
        ps.cur.p += 3;
    int rc = parse_hierarchy(&ps);
    if (rc == 0)
        rc = name_end_sites(&ps);
    if (rc == 0)
        rc = parse_motion(&ps);
    if (rc == 0)
        rc = bvh_clip_derive(ps.clip, err);
    if (rc) {
        bvh_clip_free(ps.clip);
        return rc;
    }
    *clip_out = ps.clip;
    return 0;
}
