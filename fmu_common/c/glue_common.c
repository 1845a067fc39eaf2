/*
 * glue_common.c: the part of the C glue that FMI 2.0 and FMI 3.0 share (glue_common.h), compiled into every
 * C FMU beside the glue of its version (fmi2Functions.c or fmi3Functions.c): logging and the logger categories,
 * the state checks of a call, the resources directory (file URIs, native paths, the resource marker), the life
 * cycle and the step with its time bookkeeping, the check of a value against its variable, and FMU states with
 * their serialised frame. The version's file supplies its names (glue_version) and its logger (glue_emit).
 */
#include <ctype.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "glue_common.h"

const char *const glue_categories[] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll", NULL
};

/* The statuses (the same values in FMI 2.0 and FMI 3.0). */
enum { S_OK = fmi2OK, S_WARNING = fmi2Warning, S_DISCARD = fmi2Discard, S_ERROR = fmi2Error, S_FATAL = fmi2Fatal };

/* ----------------------------------------------------------------- logging */
static int category_of(int status)
{
    switch (status) {
    case S_WARNING: return 0;
    case S_DISCARD: return 1;
    case S_ERROR: return 2;
    case S_FATAL: return 3;
    default: return GLUE_CAT_ALL;
    }
}

static void vlog(Instance *inst, int status, const char *category, const char *fmt, va_list ap, int from_backend)
{
    char text[1600];
    if (inst == NULL)
        return;
    if (category == NULL)
        category = glue_categories[category_of(status)];
    if (status < S_WARNING) {
        /* debug messages only where the host asked for them */
        int c = -1;
        for (int i = 0; i < GLUE_N_CATEGORIES; ++i)
            if (strcmp(glue_categories[i], category) == 0)
                c = i;
        if (!inst->logging_on || !(inst->log_categories & (1u << (c < 0 ? GLUE_CAT_ALL : c))))
            return;
    }
    vsnprintf(text, sizeof text, fmt, ap);
    glue_emit(inst, status, category, text, from_backend);
}

void glue_log(Instance *inst, fmi2Status status, const char *category, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, (int)status, category, fmt, ap, 1);
    va_end(ap);
}

void glue_say(Instance *inst, int status, const char *category, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, status, category, fmt, ap, 0);
    va_end(ap);
}

int glue_set_debug_logging(Instance *inst, const char *fn, int logging_on, size_t n, const char *const categories[])
{
    unsigned mask = 0;
    if (n > 0 && categories == NULL) {
        glue_say(inst, S_ERROR, NULL, "%s: categories is NULL with nCategories = %zu", fn, n);
        return 0;
    }
    for (size_t i = 0; i < n; ++i) {
        int found = -1;
        for (int k = 0; categories[i] != NULL && k < GLUE_N_CATEGORIES; ++k)
            if (strcmp(categories[i], glue_categories[k]) == 0)
                found = k;
        if (found < 0) {
            glue_say(inst, S_ERROR, NULL, "%s: unknown log category %s%.200s%s (known: logStatusWarning, "
                     "logStatusDiscard, logStatusError, logStatusFatal, logAll); nothing changed", fn,
                     categories[i] ? "\"" : "", categories[i] ? categories[i] : "NULL", categories[i] ? "\"" : "");
            return 0;
        }
        mask |= 1u << found;
    }
    if (n == 0) {
        inst->logging_on = logging_on;
        inst->log_categories = logging_on ? (1u << GLUE_N_CATEGORIES) - 1 : 0;
    } else {
        inst->log_categories = logging_on ? (inst->log_categories | mask) : (inst->log_categories & ~mask);
        inst->logging_on = inst->log_categories != 0;
    }
    return 1;
}

int glue_allowed(Instance *inst, const char *fn, unsigned mask)
{
    char states[512] = "";
    if (mask & GLUE_MASK(inst->state))
        return 1;
    for (int s = ST_INSTANTIATED; s <= ST_FATAL; ++s) {
        if ((mask & GLUE_MASK(s)) && glue_version.listed_states[s] != NULL) {
            if (states[0] != '\0')
                strncat(states, ", ", sizeof states - strlen(states) - 1);
            strncat(states, glue_version.listed_states[s], sizeof states - strlen(states) - 1);
        }
    }
    glue_say(inst, S_ERROR, NULL, "%s: not allowed in state %s of %s (allowed in: %s); nothing changed", fn,
             glue_version.state_names[inst->state], inst->name, states[0] ? states : "no state");
    return 0;
}

int glue_status(Instance *inst, int status)
{
    if (status == S_FATAL)
        inst->state = ST_FATAL;
    return status;
}

/* ----------------------------------------------------------------- the resources directory */
static int hexval(int ch)
{
    if (ch >= '0' && ch <= '9')
        return ch - '0';
    if (ch >= 'a' && ch <= 'f')
        return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F')
        return ch - 'A' + 10;
    return -1;
}

int glue_is_directory(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && (st.st_mode & S_IFMT) == S_IFDIR;
}

static int is_file(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && (st.st_mode & S_IFMT) == S_IFREG;
}

int glue_is_absolute(const char *p)
{
#ifdef _WIN32
    return (isalpha((unsigned char)p[0]) && p[1] == ':' && (p[2] == '\\' || p[2] == '/')) ||
           (p[0] == '\\' && p[1] == '\\');
#else
    return p[0] == '/';
#endif
}

char *glue_uri_path(const char *uri, char *why, size_t n)
{
    const char *p;
    char *out;
    size_t len, j = 0;
    if (strncmp(uri, "file:", 5) != 0) {
        const char *colon = strchr(uri, ':');
        if (colon != NULL && colon > uri)
            snprintf(why, n, "the scheme \"%.*s\" is not supported (only file: URIs)", (int)(colon - uri), uri);
        else
            snprintf(why, n, "it is not a URI (expected file:/path, file:///path or file://localhost/path)");
        return NULL;
    }
    p = uri + 5;
    if (strncmp(p, "//", 2) == 0) {
        const char *host = p + 2, *slash = strchr(host, '/');
        size_t hl = slash ? (size_t)(slash - host) : strlen(host);
        if (slash == NULL) {
            snprintf(why, n, "it has no path");
            return NULL;
        }
        if (!(hl == 0 || (hl == 9 && strncmp(host, "localhost", 9) == 0))) {
            snprintf(why, n, "the host \"%.*s\" is not this machine (only file:///path or file://localhost/path)",
                     (int)hl, host);
            return NULL;
        }
        p = slash;
    }
    if (*p != '/') {
        snprintf(why, n, "the path is not absolute");
        return NULL;
    }
    len = strlen(p);
    out = (char *)calloc(len + 1, 1);
    if (out == NULL) {
        snprintf(why, n, "out of memory");
        return NULL;
    }
    for (size_t i = 0; i < len; ++i) {
        if (p[i] == '%') {
            int hi = i + 2 < len ? hexval((unsigned char)p[i + 1]) : -1;
            int lo = hi >= 0 ? hexval((unsigned char)p[i + 2]) : -1;
            if (hi < 0 || lo < 0 || (hi == 0 && lo == 0)) {
                snprintf(why, n, "malformed percent-encoding at \"%.6s\"", p + i);
                free(out);
                return NULL;
            }
            out[j++] = (char)(hi * 16 + lo);
            i += 2;
        } else if (p[i] == '?' || p[i] == '#') {
            snprintf(why, n, "a file URI with a query or a fragment");
            free(out);
            return NULL;
        } else {
            out[j++] = p[i];
        }
    }
    out[j] = '\0';
#ifdef _WIN32
    /* /C:/path -> C:/path */
    if (j >= 3 && out[0] == '/' && isalpha((unsigned char)out[1]) && out[2] == ':')
        memmove(out, out + 1, j--);
#endif
    while (j > 1 && out[j - 1] == '/')
        out[--j] = '\0';
    return out;
}

int glue_has_marker(const ModelInfo *info, const char *dir)
{
    char marker[2048];
    if (info->resource_marker == NULL || info->resource_marker[0] == '\0')
        return 1;
    snprintf(marker, sizeof marker, "%s/%s", dir, info->resource_marker);
    return is_file(marker);
}

/* ----------------------------------------------------------------- instantiation */
int glue_init(GlueCore *g, unsigned magic, const ModelInfo *info, const char *name, int logging_on, char *dir)
{
    if ((g->inst.name = (char *)malloc(strlen(name) + 1)) == NULL)
        return 0;
    strcpy(g->inst.name, name);
    g->magic = magic;
    g->inst.info = info;
    g->inst.logging_on = logging_on;
    g->inst.log_categories = logging_on ? (1u << GLUE_N_CATEGORIES) - 1 : 0;
    g->inst.state = ST_INSTANTIATED;
    g->inst.resource_dir = dir;
    g->uniform = 1;
    g->last_step_status = -1;
    return 1;
}

int glue_instantiate(GlueCore *g, int fmu_type, int visible)
{
    if (g->inst.info->backend->instantiate(&g->inst, (fmi2Type)fmu_type, (fmi2Boolean)visible) <= (int)S_WARNING)
        return 1;
    /* the backend said why */
    g->magic = 0;
    free(g->inst.name);
    free(g->inst.resource_dir);
    free(g);
    return 0;
}

void glue_free(GlueCore *g)
{
    g->inst.info->backend->free_instance(&g->inst);
    glue_free_saved_states(g);
    g->magic = 0;
    free(g->inst.resource_dir);
    free(g->inst.name);
    free(g);
}

/* ----------------------------------------------------------------- life cycle */
static void reset_steps(GlueCore *g)
{
    g->steps = 0;
    g->last_h = 0.0;
    g->uniform = 1;
    g->last_step_status = -1;
}

int glue_setup_experiment(GlueCore *g, const char *fn, int tolerance_defined, double tolerance, double start_time,
                          int stop_time_defined, double stop_time)
{
    int s;
    if (!isfinite(start_time)) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: startTime = %.17g is not finite; nothing changed", fn, start_time);
        return S_ERROR;
    }
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time)) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: stopTime = %.17g must be finite and >= startTime = %.17g; nothing "
                 "changed", fn, stop_time, start_time);
        return S_ERROR;
    }
    if (tolerance_defined && !(isfinite(tolerance) && tolerance > 0.0)) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: tolerance = %.17g must be > 0 and finite; nothing changed", fn,
                 tolerance);
        return S_ERROR;
    }
    s = g->inst.info->backend->setup_experiment(&g->inst, (fmi2Boolean)tolerance_defined, tolerance, start_time,
                                                (fmi2Boolean)stop_time_defined, stop_time);
    if (s > S_WARNING)
        return glue_status(&g->inst, s);
    g->inst.start_time = g->inst.time = g->inst.last_successful_time = start_time;
    g->inst.stop_time_defined = stop_time_defined != 0;
    g->inst.stop_time = stop_time_defined ? stop_time : 0.0;
    return s;
}

int glue_enter_initialization(GlueCore *g)
{
    int s = g->inst.info->backend->enter_initialization_mode(&g->inst);
    if (s > S_WARNING)
        return glue_status(&g->inst, s);
    g->inst.state = ST_INITIALIZATION;
    return s;
}

int glue_exit_initialization(GlueCore *g)
{
    int s = g->inst.info->backend->exit_initialization_mode(&g->inst);
    if (s > S_WARNING)
        return glue_status(&g->inst, s);  /* still in initialization mode: the host may set valid values */
    g->inst.state = ST_STEP_COMPLETE;     /* no event mode: straight to step mode */
    g->inst.time = g->inst.last_successful_time = g->inst.start_time;
    reset_steps(g);
    return s;
}

int glue_terminate(GlueCore *g)
{
    int s = g->inst.info->backend->terminate(&g->inst);
    if (s > S_WARNING)
        return glue_status(&g->inst, s);
    g->inst.state = ST_TERMINATED;
    return s;
}

int glue_reset(GlueCore *g)
{
    int s = g->inst.info->backend->reset(&g->inst);
    if (s > S_WARNING)
        return glue_status(&g->inst, s);
    g->inst.state = ST_INSTANTIATED;
    g->inst.start_time = g->inst.time = g->inst.last_successful_time = 0.0;
    g->inst.stop_time = 0.0;
    g->inst.stop_time_defined = 0;
    reset_steps(g);
    return s;
}

int glue_do_step(GlueCore *g, const char *fn, double t, double h)
{
    double end;
    unsigned long long n;
    int s, uniform;
    if (!(h > 0.0 && isfinite(h))) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: communicationStepSize = %.17g must be > 0 and finite; nothing changed",
                 fn, h);
        return S_ERROR;
    }
    if (!isfinite(t) || fabs(t - g->inst.time) > GLUE_TIME_TOL * fmax(1.0, fabs(g->inst.time))) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: currentCommunicationPoint = %.17g, but %s is at time %.17g; nothing "
                 "changed", fn, t, g->inst.name, g->inst.time);
        return S_ERROR;
    }
    if (!isfinite(t + h)) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: currentCommunicationPoint + communicationStepSize = %.17g is not "
                 "finite; nothing changed", fn, t + h);
        return S_ERROR;
    }
    if (g->inst.stop_time_defined &&
        t + h > g->inst.stop_time + GLUE_TIME_TOL * fmax(1.0, fabs(g->inst.stop_time))) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: the step to %.17g goes past the stop time %.17g (%s); nothing changed",
                 fn, t + h, g->inst.stop_time, glue_version.setup_function);
        return S_ERROR;
    }
    /* time as a step count while the step size is constant (t0 + n h, the float a counting master computes) */
    n = g->steps + 1;
    uniform = n == 1 || (g->uniform && h == g->last_h);
    end = uniform ? g->inst.start_time + (double)n * h : t + h;
    s = g->inst.info->backend->do_step(&g->inst, t, h);
    if (s == S_DISCARD) {
        g->last_step_status = S_DISCARD;
        g->inst.state = ST_STEP_FAILED;   /* the state is that of t: restore an FMU state to go on */
        return s;
    }
    if (s > S_WARNING)
        return glue_status(&g->inst, s);
    g->steps = n;
    g->uniform = uniform;
    g->last_h = h;
    g->inst.time = g->inst.last_successful_time = end;
    g->last_step_status = s;
    return s;
}

/* ----------------------------------------------------------------- values */
const char *const glue_causality_names[] = {"parameter", "calculatedParameter", "input", "output", "local"};
const char *const glue_variability_names[] = {"constant", "fixed", "tunable", "discrete", "continuous"};

const char *glue_not_settable(const Instance *inst, const VarInfo *v)
{
    if (v->variability == VAR_CONSTANT)
        return "a constant: it cannot be set";
    if (v->causality == CAUS_OUTPUT)
        return "an output: it cannot be set";
    if (v->causality == CAUS_CALCULATED_PARAMETER)
        return "a calculated parameter: it cannot be set";
    if (v->causality == CAUS_LOCAL)
        return "a local variable: it cannot be set";
    if (inst->state == ST_STEP_COMPLETE && v->causality == CAUS_PARAMETER && v->variability != VAR_TUNABLE)
        return glue_version.fixed_parameter;
    return NULL;
}

int glue_check_value(const VarInfo *v, double real, int integer, const char *string, char *why, size_t n)
{
    switch (v->type) {
    case VT_REAL:
        if (isnan(real) || (isinf(real) && !v->allow_inf)) {
            snprintf(why, n, "%s = %.17g is not finite", v->name, real);
            return 0;
        }
        if (real < v->min || (v->min_exclusive && real == v->min)) {
            snprintf(why, n, "%s = %.17g is below its minimum %s%.17g", v->name, real,
                     v->min_exclusive ? "(exclusive) " : "", v->min);
            return 0;
        }
        if (real > v->max || (v->max_exclusive && real == v->max)) {
            snprintf(why, n, "%s = %.17g is above its maximum %s%.17g", v->name, real,
                     v->max_exclusive ? "(exclusive) " : "", v->max);
            return 0;
        }
        return 1;
    case VT_INTEGER:
        if ((double)integer < v->min || (double)integer > v->max ||
            (v->min_exclusive && (double)integer == v->min) || (v->max_exclusive && (double)integer == v->max)) {
            snprintf(why, n, "%s = %d is outside its range [%.17g, %.17g]%s", v->name, integer, v->min, v->max,
                     (v->min_exclusive || v->max_exclusive) ? " (a bound exclusive)" : "");
            return 0;
        }
        return 1;
    case VT_BOOLEAN:
        if (integer != 0 && integer != 1) {
            snprintf(why, n, "%s = %d is not a Boolean (%s)", v->name, integer, glue_version.boolean_values);
            return 0;
        }
        return 1;
    case VT_STRING:
        if (string == NULL) {
            snprintf(why, n, "%s = NULL is not a string", v->name);
            return 0;
        }
        return 1;
    }
    snprintf(why, n, "%s has an unknown type", v->name);
    return 0;
}

/* ----------------------------------------------------------------- FMU state */
static void free_saved(GlueSaved *s)
{
    s->magic = 0;
    free(s->payload);
    free(s);
}

void glue_free_saved_states(GlueCore *g)
{
    GlueSaved *s = g->saved;
    while (s != NULL) {
        GlueSaved *next = s->next;
        free_saved(s);
        s = next;
    }
    g->saved = NULL;
}

int glue_owns(const GlueCore *g, const GlueSaved *s)
{
    for (const GlueSaved *p = g->saved; p != NULL; p = p->next)
        if (p == s)
            return s->magic == glue_version.saved_magic;
    return 0;
}

static void unlink_state(GlueCore *g, GlueSaved *s)
{
    for (GlueSaved **p = &g->saved; *p != NULL; p = &(*p)->next) {
        if (*p == s) {
            *p = s->next;
            return;
        }
    }
}

static GlueSaved *new_state(GlueCore *g)
{
    GlueSaved *s = (GlueSaved *)calloc(1, sizeof *s);
    if (s == NULL)
        return NULL;
    s->magic = glue_version.saved_magic;
    s->owner = g;
    s->next = g->saved;
    g->saved = s;
    return s;
}

static void capture(const GlueCore *g, GlueSaved *s)
{
    s->state = g->inst.state;
    s->start_time = g->inst.start_time;
    s->stop_time = g->inst.stop_time;
    s->time = g->inst.time;
    s->last_successful_time = g->inst.last_successful_time;
    s->stop_time_defined = g->inst.stop_time_defined;
    s->steps = g->steps;
    s->last_h = g->last_h;
    s->uniform = g->uniform;
    s->last_step_status = g->last_step_status;
}

static void apply(GlueCore *g, const GlueSaved *s)
{
    g->inst.state = (GlueState)s->state;
    g->inst.start_time = s->start_time;
    g->inst.stop_time = s->stop_time;
    g->inst.time = s->time;
    g->inst.last_successful_time = s->last_successful_time;
    g->inst.stop_time_defined = s->stop_time_defined;
    g->steps = s->steps;
    g->last_h = s->last_h;
    g->uniform = s->uniform;
    g->last_step_status = s->last_step_status;
}

int glue_get_state(GlueCore *g, const char *fn, GlueSaved **target)
{
    GlueSaved *s = *target;
    unsigned char *payload = NULL;
    size_t size = 0;
    int st = g->inst.info->backend->save_state(&g->inst, &payload, &size);
    if (st > S_WARNING)
        return glue_status(&g->inst, st);
    if (s == NULL && (s = new_state(g)) == NULL) {
        free(payload);
        glue_say(&g->inst, S_ERROR, NULL, "%s: out of memory", fn);
        return S_ERROR;
    }
    free(s->payload);                     /* a state reused: its old content is freed */
    capture(g, s);
    s->payload = payload;
    s->size = size;
    *target = s;
    return st;
}

static int valid_glue_fields(const GlueSaved *s, char *why, size_t n)
{
    /* the glue never enters step canceled (no asynchronous step) or error (a refusal changes nothing) */
    if (s->state < ST_INSTANTIATED || s->state > ST_TERMINATED || s->state == ST_STEP_CANCELED) {
        snprintf(why, n, "state machine state %d is not a state an FMU state is taken in", s->state);
        return 0;
    }
    if (!isfinite(s->start_time) || !isfinite(s->stop_time) || !isfinite(s->time) ||
        !isfinite(s->last_successful_time) || !isfinite(s->last_h) || s->last_h < 0.0) {
        snprintf(why, n, "times are not finite (time %.17g, start %.17g, stop %.17g, step %.17g)", s->time,
                 s->start_time, s->stop_time, s->last_h);
        return 0;
    }
    if ((s->stop_time_defined != 0 && s->stop_time_defined != 1) || (s->uniform != 0 && s->uniform != 1) ||
        s->last_step_status < -1 || s->last_step_status > glue_version.max_step_status) {
        if (glue_version.detailed_flags)
            snprintf(why, n, "flags out of range (stop time defined %d, uniform %d, last step status %d)",
                     s->stop_time_defined, s->uniform, s->last_step_status);
        else
            snprintf(why, n, "flags out of range");
        return 0;
    }
    return 1;
}

int glue_set_state(GlueCore *g, const char *fn, GlueSaved *s)
{
    GlueSaved before;
    char why[512];
    int st;
    if (!valid_glue_fields(s, why, sizeof why)) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: the state is not valid: %s; nothing changed", fn, why);
        return S_ERROR;
    }
    capture(g, &before);
    apply(g, s);                          /* the backend restores in the state's machine state */
    st = g->inst.info->backend->restore_state(&g->inst, s->payload, s->size);
    if (st > S_WARNING) {
        apply(g, &before);
        return glue_status(&g->inst, st);
    }
    return st;
}

int glue_free_state(GlueCore *g, const char *fn, void **state)
{
    GlueSaved *s;
    if (state == NULL) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: %s is NULL", fn, glue_version.state_argument);
        return S_ERROR;
    }
    s = (GlueSaved *)*state;
    if (s == NULL)
        return S_OK;                      /* nothing to free */
    if (!glue_owns(g, s)) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: %p is not an FMU state of %s that is still allocated; nothing freed",
                 fn, (void *)s, g->inst.name);
        return S_ERROR;
    }
    unlink_state(g, s);
    free_saved(s);
    *state = NULL;
    return S_OK;
}

/* The serialised form, little-endian throughout:
 *   8 magic (FMUSTATE, FMU3STAT) | u32 format version | u32 n, model identifier | u32 n, GUID or instantiation
 *   token | i32 state | f64 start, stop, time, last successful time | i32 stop defined | u64 steps | f64 last h |
 *   i32 uniform | i32 last step status | u64 payload length | payload | u64 FNV-1a 64 of all before it */
#define FIXED_FIELDS (4 + 8 * 4 + 4 + 8 + 8 + 4 + 4 + 8)

static size_t serialized_size(const GlueCore *g, const GlueSaved *s, const char *token)
{
    return 8 + 4 + 4 + strlen(g->inst.info->model_identifier) + 4 + strlen(token) + FIXED_FIELDS + s->size + 8;
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 0xcbf29ce484222325ull;
    for (size_t i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 0x100000001b3ull;
    }
    return h;
}

static unsigned char *put_u64(unsigned char *p, uint64_t v)
{
    for (int i = 0; i < 8; ++i)
        *p++ = (unsigned char)(v >> (8 * i));
    return p;
}

static unsigned char *put_u32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; ++i)
        *p++ = (unsigned char)(v >> (8 * i));
    return p;
}

static unsigned char *put_f64(unsigned char *p, double d)
{
    uint64_t v;
    memcpy(&v, &d, 8);
    return put_u64(p, v);
}

static unsigned char *put_text(unsigned char *p, const char *s)
{
    size_t n = strlen(s);
    p = put_u32(p, (uint32_t)n);
    memcpy(p, s, n);
    return p + n;
}

static uint64_t get_u64(const unsigned char *p)
{
    uint64_t v = 0;
    for (int i = 7; i >= 0; --i)
        v = (v << 8) | p[i];
    return v;
}

static uint32_t get_u32(const unsigned char *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static double get_f64(const unsigned char *p)
{
    uint64_t v = get_u64(p);
    double d;
    memcpy(&d, &v, 8);
    return d;
}

int glue_serialized_size(GlueCore *g, const char *fn, const GlueSaved *s, const char *token, size_t *size)
{
    if (size == NULL || s == NULL || !glue_owns(g, s)) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: %s", fn, size == NULL ? "size is NULL"
                 : "the FMU state is not one of this instance that is still allocated");
        return S_ERROR;
    }
    *size = serialized_size(g, s, token);
    return S_OK;
}

int glue_serialize(GlueCore *g, const char *fn, const GlueSaved *s, const char *token, unsigned char *buffer,
                   size_t size)
{
    unsigned char *p;
    size_t need;
    if (s == NULL || !glue_owns(g, s)) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: the FMU state is not one of this instance that is still allocated",
                 fn);
        return S_ERROR;
    }
    need = serialized_size(g, s, token);
    if (buffer == NULL || size < need) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: the buffer %s%zu bytes, the state needs %zu (%s); nothing written", fn,
                 buffer == NULL ? "is NULL, " : "has ", buffer == NULL ? (size_t)0 : size, need,
                 glue_version.size_function);
        return S_ERROR;
    }
    p = buffer;
    memcpy(p, glue_version.state_magic, 8);
    p = put_u32(p + 8, GLUE_FORMAT_VERSION);
    p = put_text(p, g->inst.info->model_identifier);
    p = put_text(p, token);
    p = put_u32(p, (uint32_t)(int32_t)s->state);
    p = put_f64(p, s->start_time);
    p = put_f64(p, s->stop_time);
    p = put_f64(p, s->time);
    p = put_f64(p, s->last_successful_time);
    p = put_u32(p, (uint32_t)s->stop_time_defined);
    p = put_u64(p, s->steps);
    p = put_f64(p, s->last_h);
    p = put_u32(p, (uint32_t)s->uniform);
    p = put_u32(p, (uint32_t)(int32_t)s->last_step_status);
    p = put_u64(p, (uint64_t)s->size);
    if (s->size)
        memcpy(p, s->payload, s->size);
    p += s->size;
    put_u64(p, fnv1a(buffer, (size_t)(p - buffer)));
    return S_OK;
}

int glue_deserialize(GlueCore *g, const char *fn, const unsigned char *b, size_t size, const char *token,
                     GlueSaved *reuse, GlueSaved **out)
{
    const char *id = g->inst.info->model_identifier, *tn = glue_version.token_name;
    const unsigned char *p;
    GlueSaved tmp, *s;
    unsigned char *copy = NULL;
    char why[512];
    size_t nid, ntok, payload;
#define BAD(...) do { snprintf(why, sizeof why, __VA_ARGS__); goto refused; } while (0)
    if (b == NULL)
        BAD("serializedState is NULL");
    if (size < 8 + 4 + 4 || memcmp(b, glue_version.state_magic, 8) != 0)
        BAD("%zu bytes that are not a serialised FMU state of this %sglue (no magic \"%.8s\")", size,
            glue_version.glue_name, (const char *)glue_version.state_magic);
    if (get_u32(b + 8) != GLUE_FORMAT_VERSION)
        BAD("state format version %u, this FMU reads version %u", (unsigned)get_u32(b + 8), GLUE_FORMAT_VERSION);
    nid = get_u32(b + 12);
    if (nid > size - 16 || size - 16 - nid < 4)
        BAD("truncated: %zu bytes", size);
    ntok = get_u32(b + 16 + nid);
    if (ntok > size - 20 - nid || size - 20 - nid - ntok < FIXED_FIELDS + 8)
        BAD("truncated: %zu bytes", size);
    if (nid != strlen(id) || memcmp(b + 16, id, nid) != 0 || ntok != strlen(token) ||
        memcmp(b + 20 + nid, token, ntok) != 0)
        BAD("the state belongs to %.*s (%s %.*s), not to %s (%s %s)", (int)(nid < 100 ? nid : 100), b + 16, tn,
            (int)(ntok < 100 ? ntok : 100), b + 20 + nid, id, tn, token);
    p = b + 20 + nid + ntok;
    memset(&tmp, 0, sizeof tmp);
    tmp.state = (int32_t)get_u32(p);
    tmp.start_time = get_f64(p + 4);
    tmp.stop_time = get_f64(p + 12);
    tmp.time = get_f64(p + 20);
    tmp.last_successful_time = get_f64(p + 28);
    tmp.stop_time_defined = (int32_t)get_u32(p + 36);
    tmp.steps = get_u64(p + 40);
    tmp.last_h = get_f64(p + 48);
    tmp.uniform = (int32_t)get_u32(p + 56);
    tmp.last_step_status = (int32_t)get_u32(p + 60);
    payload = (size_t)get_u64(p + 64);
    p += FIXED_FIELDS;
    if (payload != (size_t)(size - (size_t)(p - b) - 8))
        BAD("truncated or padded: %zu bytes, the header says %zu bytes of content, %zu are there", size, payload,
            size - (size_t)(p - b) - 8);
    if (fnv1a(b, size - 8) != get_u64(b + size - 8))
        BAD("the content does not match its checksum (corrupted)");
    if (!valid_glue_fields(&tmp, why, sizeof why))
        goto refused;
#undef BAD
    if (payload > 0 && (copy = (unsigned char *)malloc(payload)) == NULL) {
        glue_say(&g->inst, S_ERROR, NULL, "%s: out of memory", fn);
        return S_ERROR;
    }
    if (payload)
        memcpy(copy, p, payload);
    s = reuse;
    if (s == NULL && (s = new_state(g)) == NULL) {
        free(copy);
        glue_say(&g->inst, S_ERROR, NULL, "%s: out of memory", fn);
        return S_ERROR;
    }
    free(s->payload);                     /* an existing state of this instance is overwritten */
    tmp.magic = glue_version.saved_magic;
    tmp.owner = g;
    tmp.next = s->next;
    tmp.payload = copy;
    tmp.size = payload;
    *s = tmp;
    *out = s;
    return S_OK;
refused:
    glue_say(&g->inst, S_ERROR, NULL, "%s: refused: %s; no state made", fn, why);
    return S_ERROR;
}
