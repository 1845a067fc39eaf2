/*
 * fmi2Functions.c: the generic FMI 2.0 co-simulation glue, one source for every unit.
 *
 * It exports every fmi2 function and holds what the standard asks of an FMU (docs/interface.md, "The C
 * glue"): the state machine of FMI 2.0 section 4.2.4, the checks of instanceName, fmuType, GUID and
 * resource location, value references, types, causality and variability, declared bounds, statuses with
 * the reason logged, the logger categories, and the framing of FMU states. A unit's backend (glue.h) is
 * called only for calls that passed these checks. A refused call returns fmi2Error with a logged reason
 * naming the function and the state, changes nothing, and leaves the instance usable.
 *
 * The unit is given by config.h (MODEL_INFO, generated). Compiled with the project's flags; only the fmi2
 * functions are exported (-fvisibility=hidden).
 */
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "glue.h"
#include "config.h"

#define GLUE_MAGIC 0x474C5545u            /* "GLUE": a live instance */
#define SAVED_MAGIC 0x53415645u           /* "SAVE": a live FMU state */
#define FORMAT_VERSION 1u                 /* of the serialised FMU state */
static const unsigned char STATE_MAGIC[8] = {'F', 'M', 'U', 'S', 'T', 'A', 'T', 'E'};
#define TIME_TOL 1e-9                     /* relative tolerance of currentCommunicationPoint and the stop time */

/* The logger categories of the model description (fmu_common/cfmu.py writes the same list). */
static const char *const CATEGORIES[] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll", NULL
};
#define N_CATEGORIES 5
#define CAT_ALL 4

static const char *const STATE_NAMES[] = {
    "instantiated", "initialization mode", "step complete", "step failed", "step canceled", "terminated",
    "error", "fatal"
};

/* ----------------------------------------------------------------- the instance */
typedef struct SavedState SavedState;

typedef struct {
    Instance inst;                        /* first: what the backend sees */
    unsigned magic;
    unsigned long long steps;             /* steps since fmi2ExitInitializationMode */
    double last_h;                        /* the last step size */
    int uniform;                          /* every step so far had the size last_h: time = start + steps * h */
    int last_step_status;                 /* of the last fmi2DoStep (-1: none yet) */
    SavedState *saved;                    /* the FMU states of this instance not yet freed */
} Glue;

struct SavedState {
    unsigned magic;
    Glue *owner;
    SavedState *next;
    /* the glue's own state */
    int state;
    double start_time, stop_time, time, last_successful_time;
    int stop_time_defined;
    unsigned long long steps;
    double last_h;
    int uniform, last_step_status;
    /* the backend's payload */
    unsigned char *payload;
    size_t size;
};

#define MASK(s) (1u << (s))
#define ANY_LIVE (MASK(ST_INSTANTIATED) | MASK(ST_INITIALIZATION) | MASK(ST_STEP_COMPLETE) | \
                  MASK(ST_STEP_FAILED) | MASK(ST_STEP_CANCELED) | MASK(ST_TERMINATED) | MASK(ST_ERROR))
#define GETTABLE (MASK(ST_INITIALIZATION) | MASK(ST_STEP_COMPLETE) | MASK(ST_STEP_FAILED) | \
                  MASK(ST_STEP_CANCELED) | MASK(ST_TERMINATED) | MASK(ST_ERROR))
#define SETTABLE (MASK(ST_INSTANTIATED) | MASK(ST_INITIALIZATION) | MASK(ST_STEP_COMPLETE))
#define STATUS_QUERY (MASK(ST_STEP_COMPLETE) | MASK(ST_STEP_FAILED) | MASK(ST_STEP_CANCELED) | MASK(ST_TERMINATED))

/* ----------------------------------------------------------------- logging */
static void host_log(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status, const char *category,
                     const char *text)
{
    char escaped[2048];
    size_t j = 0;
    if (cb == NULL || cb->logger == NULL)
        return;
    /* the host's logger takes a format string: a '%' of the message is written as "%%" */
    for (size_t i = 0; text[i] != '\0' && j + 2 < sizeof escaped; ++i) {
        if (text[i] == '%')
            escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    cb->logger(cb->componentEnvironment, name ? name : "?", status, category ? category : "logAll", escaped);
}

static int category_of(fmi2Status status)
{
    switch (status) {
    case fmi2Warning: return 0;
    case fmi2Discard: return 1;
    case fmi2Error: return 2;
    case fmi2Fatal: return 3;
    default: return CAT_ALL;
    }
}

void glue_log(Instance *inst, fmi2Status status, const char *category, const char *fmt, ...)
{
    char text[1600];
    va_list ap;
    if (inst == NULL)
        return;
    if (category == NULL)
        category = CATEGORIES[category_of(status)];
    if (status < fmi2Warning) {
        /* debug messages only where the host asked for them */
        int c = -1;
        for (int i = 0; i < N_CATEGORIES; ++i)
            if (strcmp(CATEGORIES[i], category) == 0)
                c = i;
        if (!inst->logging_on || !(inst->log_categories & (1u << (c < 0 ? CAT_ALL : c))))
            return;
    }
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    host_log(&inst->callbacks, inst->name, status, category, text);
}

/* The instance behind c, or NULL (nothing can be logged then). */
static Glue *glue_of(fmi2Component c)
{
    Glue *g = (Glue *)c;
    return (g != NULL && g->magic == GLUE_MAGIC) ? g : NULL;
}

/* Whether fn may be called in the instance's state; logs the refusal. */
static int allowed(Glue *g, const char *fn, unsigned mask)
{
    char states[256] = "";
    if (mask & MASK(g->inst.state))
        return 1;
    for (int s = ST_INSTANTIATED; s <= ST_FATAL; ++s) {
        if (mask & MASK(s)) {
            if (states[0] != '\0')
                strncat(states, ", ", sizeof states - strlen(states) - 1);
            strncat(states, STATE_NAMES[s], sizeof states - strlen(states) - 1);
        }
    }
    glue_log(&g->inst, fmi2Error, NULL, "%s: not allowed in state %s of %s (allowed in: %s); nothing changed",
             fn, STATE_NAMES[g->inst.state], g->inst.name, states[0] ? states : "no state");
    return 0;
}

/* The status of a backend call: fmi2Fatal makes the instance fatal; anything else leaves the state. */
static fmi2Status backend_status(Glue *g, fmi2Status s)
{
    if (s == fmi2Fatal)
        g->inst.state = ST_FATAL;
    return s;
}

#define GLUE(fn, mask) \
    Glue *g = glue_of(c); \
    if (g == NULL) \
        return fmi2Error; \
    if (!allowed(g, fn, mask)) \
        return fmi2Error

/* ----------------------------------------------------------------- platform and version */
const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    unsigned mask = 0;
    GLUE("fmi2SetDebugLogging", ANY_LIVE);
    if (loggingOn != fmi2True && loggingOn != fmi2False) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetDebugLogging: loggingOn = %d is not fmi2True or fmi2False",
                 (int)loggingOn);
        return fmi2Error;
    }
    if (nCategories > 0 && categories == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetDebugLogging: categories is NULL with nCategories = %zu",
                 nCategories);
        return fmi2Error;
    }
    for (size_t i = 0; i < nCategories; ++i) {
        int found = -1;
        for (int k = 0; categories[i] != NULL && k < N_CATEGORIES; ++k)
            if (strcmp(categories[i], CATEGORIES[k]) == 0)
                found = k;
        if (found < 0) {
            glue_log(&g->inst, fmi2Error, NULL, "fmi2SetDebugLogging: unknown log category %s%.200s%s (known: "
                     "logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, logAll); nothing changed",
                     categories[i] ? "\"" : "", categories[i] ? categories[i] : "NULL", categories[i] ? "\"" : "");
            return fmi2Error;
        }
        mask |= 1u << found;
    }
    if (nCategories == 0) {
        g->inst.logging_on = loggingOn;
        g->inst.log_categories = loggingOn ? (1u << N_CATEGORIES) - 1 : 0;
    } else {
        g->inst.log_categories = loggingOn ? (g->inst.log_categories | mask) : (g->inst.log_categories & ~mask);
        g->inst.logging_on = g->inst.log_categories != 0;
    }
    return fmi2OK;
}

/* ----------------------------------------------------------------- the resource location */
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

static int is_directory(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && (st.st_mode & S_IFMT) == S_IFDIR;
}

static int is_file(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && (st.st_mode & S_IFMT) == S_IFREG;
}

/* The absolute path of the file URI `uri` (RFC 8089: file:/p, file:///p, file://localhost/p, percent-encoded;
 * on Windows also file:///C:/p), no trailing slash, in a new string; NULL and the reason in why if it is not one. */
static char *uri_path(const char *uri, char *why, size_t n)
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

/* ----------------------------------------------------------------- instantiation */
static void free_saved_states(Glue *g);

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const ModelInfo *info = &MODEL_INFO;
    const char *name = (instanceName != NULL && instanceName[0] != '\0') ? instanceName : "?";
    char why[1024], message[1600];
    char *dir = NULL;
    Glue *g;
    int blank = 1;                       /* no character that is not white space (FMI 2.0 section 2.1.5) */

    for (const char *p = instanceName; p != NULL && *p != '\0' && blank; ++p)
        blank = isspace((unsigned char)*p) != 0;

    if (functions == NULL)
        return NULL;                     /* nothing can be logged: refused without a message */
#define REFUSE(...) do { snprintf(message, sizeof message, __VA_ARGS__); \
        host_log(functions, name, fmi2Error, "logStatusError", message); free(dir); return NULL; } while (0)
    if (blank)
        REFUSE("fmi2Instantiate: instanceName is %s: an instance needs a name with a character that is not white "
               "space; not instantiated", instanceName == NULL ? "NULL" : instanceName[0] == '\0' ? "empty"
               : "white space only");
    if (fmuType != fmi2CoSimulation)
        REFUSE("fmi2Instantiate: fmuType %s is not supported: %s is a co-simulation FMU only (fmi2CoSimulation = "
               "1); not instantiated", fmuType == fmi2ModelExchange ? "fmi2ModelExchange (0)" : "unknown",
               info->model_identifier);
    if (fmuGUID == NULL || strcmp(fmuGUID, info->guid) != 0)
        REFUSE("fmi2Instantiate: wrong GUID \"%.200s\": this FMU (%s) has GUID \"%s\"; not instantiated",
               fmuGUID ? fmuGUID : "(NULL)", info->model_identifier, info->guid);
    if (fmuResourceLocation == NULL || fmuResourceLocation[0] == '\0')
        REFUSE("fmi2Instantiate: fmuResourceLocation is %s: expected the file URI of this FMU's resources "
               "directory; not instantiated", fmuResourceLocation == NULL ? "NULL" : "empty");
    dir = uri_path(fmuResourceLocation, why, sizeof why);
    if (dir == NULL)
        REFUSE("fmi2Instantiate: fmuResourceLocation \"%.500s\" is refused: %s; not instantiated",
               fmuResourceLocation, why);
    if (!is_directory(dir))
        REFUSE("fmi2Instantiate: fmuResourceLocation \"%.500s\": the directory %.500s does not exist; not "
               "instantiated", fmuResourceLocation, dir);
    if (info->resource_marker != NULL && info->resource_marker[0] != '\0') {
        char marker[2048];
        snprintf(marker, sizeof marker, "%s/%s", dir, info->resource_marker);
        if (!is_file(marker))
            REFUSE("fmi2Instantiate: fmuResourceLocation \"%.500s\" is not the resources directory of %s (no "
                   "file %s in it; another FMU's?); not instantiated", fmuResourceLocation,
                   info->model_identifier, info->resource_marker);
    }
    g = (Glue *)calloc(1, sizeof *g);
    if (g == NULL || (g->inst.name = (char *)malloc(strlen(instanceName) + 1)) == NULL) {
        free(g);
        REFUSE("fmi2Instantiate: out of memory; not instantiated");
    }
#undef REFUSE
    strcpy(g->inst.name, instanceName);
    g->magic = GLUE_MAGIC;
    g->inst.info = info;
    g->inst.callbacks = *functions;
    g->inst.logging_on = loggingOn == fmi2True;
    g->inst.log_categories = g->inst.logging_on ? (1u << N_CATEGORIES) - 1 : 0;
    g->inst.state = ST_INSTANTIATED;
    g->inst.resource_dir = dir;
    g->uniform = 1;
    g->last_step_status = -1;
    if (info->backend->instantiate(&g->inst, fmuType, visible) > fmi2Warning) {
        /* the backend said why */
        g->magic = 0;
        free(g->inst.name);
        free(dir);
        free(g);
        return NULL;
    }
    glue_log(&g->inst, fmi2OK, "logAll", "fmi2Instantiate: %s instantiated (GUID %s, resources %s)",
             info->model_identifier, info->guid, dir);
    return g;
}

void fmi2FreeInstance(fmi2Component c)
{
    Glue *g = glue_of(c);
    if (g == NULL)
        return;
    if (!(MASK(g->inst.state) & (ANY_LIVE | MASK(ST_FATAL))))
        return;
    g->inst.info->backend->free_instance(&g->inst);
    free_saved_states(g);
    g->magic = 0;
    free(g->inst.resource_dir);
    free(g->inst.name);
    free(g);
}

/* ----------------------------------------------------------------- life cycle */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fmi2Status s;
    GLUE("fmi2SetupExperiment", MASK(ST_INSTANTIATED));
    if (!isfinite(startTime)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetupExperiment: startTime = %.17g is not finite; nothing changed",
                 startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetupExperiment: stopTime = %.17g must be finite and >= startTime "
                 "= %.17g; nothing changed", stopTime, startTime);
        return fmi2Error;
    }
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0.0)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetupExperiment: tolerance = %.17g must be > 0 and finite; "
                 "nothing changed", tolerance);
        return fmi2Error;
    }
    s = g->inst.info->backend->setup_experiment(&g->inst, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                                stopTime);
    if (s > fmi2Warning)
        return backend_status(g, s);
    g->inst.start_time = g->inst.time = g->inst.last_successful_time = startTime;
    g->inst.stop_time_defined = stopTimeDefined != fmi2False;
    g->inst.stop_time = stopTimeDefined ? stopTime : 0.0;
    return s;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    fmi2Status s;
    GLUE("fmi2EnterInitializationMode", MASK(ST_INSTANTIATED));
    s = g->inst.info->backend->enter_initialization_mode(&g->inst);
    if (s > fmi2Warning)
        return backend_status(g, s);
    g->inst.state = ST_INITIALIZATION;
    return s;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    fmi2Status s;
    GLUE("fmi2ExitInitializationMode", MASK(ST_INITIALIZATION));
    s = g->inst.info->backend->exit_initialization_mode(&g->inst);
    if (s > fmi2Warning)
        return backend_status(g, s);      /* still in initialization mode: the host may set valid values */
    g->inst.state = ST_STEP_COMPLETE;
    g->inst.time = g->inst.last_successful_time = g->inst.start_time;
    g->steps = 0;
    g->last_h = 0.0;
    g->uniform = 1;
    g->last_step_status = -1;
    return s;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    fmi2Status s;
    GLUE("fmi2Terminate", MASK(ST_STEP_COMPLETE) | MASK(ST_STEP_FAILED));
    s = g->inst.info->backend->terminate(&g->inst);
    if (s > fmi2Warning)
        return backend_status(g, s);
    g->inst.state = ST_TERMINATED;
    return s;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    fmi2Status s;
    GLUE("fmi2Reset", ANY_LIVE);
    s = g->inst.info->backend->reset(&g->inst);
    if (s > fmi2Warning)
        return backend_status(g, s);
    g->inst.state = ST_INSTANTIATED;
    g->inst.start_time = g->inst.time = g->inst.last_successful_time = 0.0;
    g->inst.stop_time = 0.0;
    g->inst.stop_time_defined = 0;
    g->steps = 0;
    g->last_h = 0.0;
    g->uniform = 1;
    g->last_step_status = -1;
    return s;
}

/* ----------------------------------------------------------------- values */
static const char *const A_TYPE[] = {"a Real", "an Integer", "a Boolean", "a String"};
static const char *const CAUSALITY_NAMES[] = {"parameter", "calculatedParameter", "input", "output", "local"};
static const char *const VARIABILITY_NAMES[] = {"constant", "fixed", "tunable", "discrete", "continuous"};

static const VarInfo *find_var(const ModelInfo *info, fmi2ValueReference vr)
{
    size_t lo = 0, hi = info->n_vars;
    if (vr < hi && info->vars[vr].vr == vr)
        return &info->vars[vr];   /* value references 0 .. n-1 */
    while (lo < hi) {                     /* ordered by value reference */
        size_t mid = lo + (hi - lo) / 2;
        if (info->vars[mid].vr == vr)
            return &info->vars[mid];
        if (info->vars[mid].vr < vr)
            lo = mid + 1;
        else
            hi = mid;
    }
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
        if (integer != fmi2True && integer != fmi2False) {
            snprintf(why, n, "%s = %d is not a Boolean (fmi2True = 1 or fmi2False = 0)", v->name, integer);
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

/* Check the arguments of a get or set: instance state, NULL arrays, every value reference known and of type t,
 * and for a set that each variable may be set now and each value is legal. Logs the first problems. */
static int check_vrs(Glue *g, const char *fn, VarType t, const fmi2ValueReference vr[], size_t nvr,
                     const void *value, int set)
{
    char why[1024];
    int ok = 1;
    if (nvr == 0)
        return 1;
    if (vr == NULL || value == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "%s: %s is NULL with nvr = %zu; nothing %s", fn,
                 vr == NULL ? "vr" : "value", nvr, set ? "set" : "returned");
        return 0;
    }
    for (size_t i = 0; i < nvr; ++i) {
        const VarInfo *v = find_var(g->inst.info, vr[i]);
        const char *problem = NULL;
        if (v == NULL) {
            glue_log(&g->inst, fmi2Error, NULL, "%s: value reference %u (vr[%zu]) is not a variable of %s; nothing "
                     "%s", fn, (unsigned)vr[i], i, g->inst.info->model_identifier, set ? "set" : "returned");
            ok = 0;
            continue;
        }
        if (v->type != t) {
            glue_log(&g->inst, fmi2Error, NULL, "%s: %s (value reference %u) is %s variable, not %s; nothing %s",
                     fn, v->name, (unsigned)vr[i], A_TYPE[v->type], A_TYPE[t], set ? "set" : "returned");
            ok = 0;
            continue;
        }
        if (!set)
            continue;
        /* what may be set in which state (FMI 2.0 section 4.2.4, footnotes 1, 3, 6) */
        if (v->causality == CAUS_OUTPUT || v->causality == CAUS_CALCULATED_PARAMETER ||
            v->variability == VAR_CONSTANT)
            problem = v->variability == VAR_CONSTANT ? "a constant: it cannot be set"
                      : v->causality == CAUS_OUTPUT ? "an output: it cannot be set"
                                                    : "a calculated parameter: it cannot be set";
        else if (v->causality == CAUS_LOCAL)
            problem = "a local variable: it cannot be set";
        else if (g->inst.state == ST_STEP_COMPLETE && v->causality == CAUS_PARAMETER &&
                 v->variability != VAR_TUNABLE)
            problem = "a fixed parameter: it can be set only before fmi2ExitInitializationMode";
        if (problem != NULL) {
            glue_log(&g->inst, fmi2Error, NULL, "%s: %s (value reference %u, %s, %s) is %s (now in %s); nothing set",
                     fn, v->name, (unsigned)vr[i], CAUSALITY_NAMES[v->causality], VARIABILITY_NAMES[v->variability],
                     problem, STATE_NAMES[g->inst.state]);
            ok = 0;
            continue;
        }
        {
            double r = 0.0;
            int k = 0;
            const char *s = NULL;
            if (t == VT_REAL)
                r = ((const fmi2Real *)value)[i];
            else if (t == VT_INTEGER || t == VT_BOOLEAN)
                k = ((const int *)value)[i];
            else
                s = ((const fmi2String *)value)[i];
            if (!glue_check_value(v, r, k, s, why, sizeof why)) {
                glue_log(&g->inst, fmi2Error, NULL, "%s: %s (value reference %u, vr[%zu]); nothing set", fn, why,
                         (unsigned)vr[i], i);
                ok = 0;
            }
        }
    }
    return ok;
}

#define GETTER(fn, T, VT, call) \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) \
    { \
        GLUE(#fn, GETTABLE); \
        if (!check_vrs(g, #fn, VT, vr, nvr, value, 0)) \
            return fmi2Error; \
        if (nvr == 0) \
            return fmi2OK; \
        return backend_status(g, g->inst.info->backend->call(&g->inst, vr, nvr, value)); \
    }

#define SETTER(fn, T, VT, call) \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const T value[]) \
    { \
        GLUE(#fn, SETTABLE); \
        if (!check_vrs(g, #fn, VT, vr, nvr, value, 1)) \
            return fmi2Error; \
        if (nvr == 0) \
            return fmi2OK; \
        return backend_status(g, g->inst.info->backend->call(&g->inst, vr, nvr, value)); \
    }

GETTER(fmi2GetReal, fmi2Real, VT_REAL, get_real)
GETTER(fmi2GetInteger, fmi2Integer, VT_INTEGER, get_integer)
GETTER(fmi2GetBoolean, fmi2Boolean, VT_BOOLEAN, get_boolean)
GETTER(fmi2GetString, fmi2String, VT_STRING, get_string)
SETTER(fmi2SetReal, fmi2Real, VT_REAL, set_real)
SETTER(fmi2SetInteger, fmi2Integer, VT_INTEGER, set_integer)
SETTER(fmi2SetBoolean, fmi2Boolean, VT_BOOLEAN, set_boolean)
SETTER(fmi2SetString, fmi2String, VT_STRING, set_string)

/* ----------------------------------------------------------------- FMU state */
static void free_saved_states(Glue *g)
{
    SavedState *s = g->saved;
    while (s != NULL) {
        SavedState *next = s->next;
        s->magic = 0;
        free(s->payload);
        free(s);
        s = next;
    }
    g->saved = NULL;
}

/* Whether s is a live state of g (only such a pointer is ever dereferenced). */
static int owns(Glue *g, SavedState *s)
{
    for (SavedState *p = g->saved; p != NULL; p = p->next)
        if (p == s)
            return s->magic == SAVED_MAGIC;
    return 0;
}

static void unlink_state(Glue *g, SavedState *s)
{
    for (SavedState **p = &g->saved; *p != NULL; p = &(*p)->next) {
        if (*p == s) {
            *p = s->next;
            return;
        }
    }
}

static void capture(Glue *g, SavedState *s)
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

static void apply(Glue *g, const SavedState *s)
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

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    SavedState *s;
    unsigned char *payload = NULL;
    size_t size = 0;
    fmi2Status st;
    GLUE("fmi2GetFMUstate", ANY_LIVE);
    if (FMUstate == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    s = (SavedState *)*FMUstate;
    if (s != NULL && !owns(g, s)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2GetFMUstate: *FMUstate = %p is not a state of %s that is still "
                 "allocated (pass NULL for a new state); nothing changed", (void *)s, g->inst.name);
        return fmi2Error;
    }
    st = g->inst.info->backend->save_state(&g->inst, &payload, &size);
    if (st > fmi2Warning)
        return backend_status(g, st);
    if (s == NULL) {
        s = (SavedState *)calloc(1, sizeof *s);
        if (s == NULL) {
            free(payload);
            glue_log(&g->inst, fmi2Error, NULL, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
        s->magic = SAVED_MAGIC;
        s->owner = g;
        s->next = g->saved;
        g->saved = s;
    } else {
        free(s->payload);                 /* the state reused: its old content is freed */
    }
    capture(g, s);
    s->payload = payload;
    s->size = size;
    *FMUstate = s;
    return st;
}

static int valid_glue_fields(const SavedState *s, char *why, size_t n)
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
        s->last_step_status < -1 || s->last_step_status > fmi2Pending) {
        snprintf(why, n, "flags out of range");
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    SavedState *s = (SavedState *)FMUstate, before;
    fmi2Status st;
    char why[512];
    GLUE("fmi2SetFMUstate", ANY_LIVE);
    if (s == NULL || !owns(g, s)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetFMUstate: %p is not an FMU state of %s (one from "
                 "fmi2GetFMUstate or fmi2DeSerializeFMUstate of this instance, not yet freed); nothing changed",
                 (void *)s, g->inst.name);
        return fmi2Error;
    }
    if (!valid_glue_fields(s, why, sizeof why)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetFMUstate: the state is not valid: %s; nothing changed", why);
        return fmi2Error;
    }
    capture(g, &before);
    apply(g, s);                          /* the backend restores in the state's machine state */
    st = g->inst.info->backend->restore_state(&g->inst, s->payload, s->size);
    if (st > fmi2Warning) {
        apply(g, &before);
        return backend_status(g, st);
    }
    return st;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    SavedState *s;
    GLUE("fmi2FreeFMUstate", ANY_LIVE);
    if (FMUstate == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2FreeFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    s = (SavedState *)*FMUstate;
    if (s == NULL)
        return fmi2OK;                    /* nothing to free */
    if (!owns(g, s)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2FreeFMUstate: %p is not an FMU state of %s that is still "
                 "allocated; nothing freed", (void *)s, g->inst.name);
        return fmi2Error;
    }
    unlink_state(g, s);
    s->magic = 0;
    free(s->payload);
    free(s);
    *FMUstate = NULL;
    return fmi2OK;
}

/* The serialised form, little-endian throughout:
 *   8 magic "FMUSTATE" | u32 format version | u32 n, model identifier | u32 n, GUID |
 *   i32 state | f64 start, stop, time, last successful time | i32 stop defined | u64 steps | f64 last h |
 *   i32 uniform | i32 last step status | u64 payload length | payload | u64 FNV-1a 64 of all before it */
#define FIXED_FIELDS (4 + 8 * 4 + 4 + 8 + 8 + 4 + 4 + 8)

static size_t serialized_size(const ModelInfo *info, const SavedState *s)
{
    return 8 + 4 + 4 + strlen(info->model_identifier) + 4 + strlen(info->guid) + FIXED_FIELDS + s->size + 8;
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

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    SavedState *s = (SavedState *)FMUstate;
    GLUE("fmi2SerializedFMUstateSize", ANY_LIVE);
    if (size == NULL || s == NULL || !owns(g, s)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SerializedFMUstateSize: %s", size == NULL ? "size is NULL"
                 : "the FMU state is not one of this instance that is still allocated");
        return fmi2Error;
    }
    *size = serialized_size(g->inst.info, s);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    SavedState *s = (SavedState *)FMUstate;
    const ModelInfo *info;
    unsigned char *p;
    size_t need;
    GLUE("fmi2SerializeFMUstate", ANY_LIVE);
    info = g->inst.info;
    if (s == NULL || !owns(g, s)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SerializeFMUstate: the FMU state is not one of this instance that "
                 "is still allocated");
        return fmi2Error;
    }
    need = serialized_size(info, s);
    if (serializedState == NULL || size < need) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SerializeFMUstate: the buffer %s%zu bytes, the state needs %zu "
                 "(fmi2SerializedFMUstateSize); nothing written", serializedState == NULL ? "is NULL, " : "has ",
                 serializedState == NULL ? (size_t)0 : size, need);
        return fmi2Error;
    }
    p = (unsigned char *)serializedState;
    memcpy(p, STATE_MAGIC, 8);
    p = put_u32(p + 8, FORMAT_VERSION);
    p = put_text(p, info->model_identifier);
    p = put_text(p, info->guid);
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
    put_u64(p, fnv1a((const unsigned char *)serializedState, (size_t)(p - (unsigned char *)serializedState)));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    const unsigned char *b = (const unsigned char *)serializedState, *p;
    const ModelInfo *info;
    SavedState tmp, *s, *reuse;
    unsigned char *copy;
    char why[512];
    size_t nid, ngu, payload;
    GLUE("fmi2DeSerializeFMUstate", ANY_LIVE);
    info = g->inst.info;
#define BAD(...) do { snprintf(why, sizeof why, __VA_ARGS__); goto refused; } while (0)
    if (FMUstate == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2DeSerializeFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    if (b == NULL)
        BAD("serializedState is NULL");
    if (size < 8 + 4 + 4 || memcmp(b, STATE_MAGIC, 8) != 0)
        BAD("%zu bytes that are not a serialised FMU state of this glue (no magic \"FMUSTATE\")", size);
    if (get_u32(b + 8) != FORMAT_VERSION)
        BAD("state format version %u, this FMU reads version %u", (unsigned)get_u32(b + 8), FORMAT_VERSION);
    nid = get_u32(b + 12);
    if (nid > size - 16 || size - 16 - nid < 4)
        BAD("truncated: %zu bytes", size);
    ngu = get_u32(b + 16 + nid);
    if (ngu > size - 20 - nid || size - 20 - nid - ngu < FIXED_FIELDS + 8)
        BAD("truncated: %zu bytes", size);
    if (nid != strlen(info->model_identifier) || memcmp(b + 16, info->model_identifier, nid) != 0 ||
        ngu != strlen(info->guid) || memcmp(b + 20 + nid, info->guid, ngu) != 0)
        BAD("the state belongs to %.*s (GUID %.*s), not to %s (GUID %s)", (int)(nid < 100 ? nid : 100), b + 16,
            (int)(ngu < 100 ? ngu : 100), b + 20 + nid, info->model_identifier, info->guid);
    p = b + 20 + nid + ngu;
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
    /* a live state of this instance in *FMUstate is reused; anything else there is not read: a new state */
    reuse = *FMUstate != NULL && owns(g, (SavedState *)*FMUstate) ? (SavedState *)*FMUstate : NULL;
    s = reuse != NULL ? reuse : (SavedState *)calloc(1, sizeof *s);
    copy = payload > 0 ? (unsigned char *)malloc(payload) : NULL;
    if (s == NULL || (payload > 0 && copy == NULL)) {
        if (reuse == NULL)
            free(s);
        free(copy);
        glue_log(&g->inst, fmi2Error, NULL, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    if (reuse != NULL) {
        free(reuse->payload);
        tmp.next = reuse->next;
    } else {
        tmp.next = g->saved;
        g->saved = s;
    }
    if (payload)
        memcpy(copy, p, payload);
    tmp.payload = copy;
    tmp.size = payload;
    tmp.magic = SAVED_MAGIC;
    tmp.owner = g;
    *s = tmp;
    *FMUstate = s;
    return fmi2OK;
refused:
    glue_log(&g->inst, fmi2Error, NULL, "fmi2DeSerializeFMUstate: refused: %s; no state made", why);
    return fmi2Error;
}

/* ----------------------------------------------------------------- derivatives: not provided */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    GLUE("fmi2GetDirectionalDerivative", GETTABLE);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    glue_log(&g->inst, fmi2Error, NULL, "fmi2GetDirectionalDerivative: not provided by %s "
             "(providesDirectionalDerivative=\"false\")", g->inst.info->model_identifier);
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    GLUE("fmi2SetRealInputDerivatives", SETTABLE);
    (void)vr; (void)nvr; (void)order; (void)value;
    glue_log(&g->inst, fmi2Error, NULL, "fmi2SetRealInputDerivatives: not provided by %s "
             "(canInterpolateInputs=\"false\")", g->inst.info->model_identifier);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    GLUE("fmi2GetRealOutputDerivatives", MASK(ST_STEP_COMPLETE) | MASK(ST_STEP_FAILED) | MASK(ST_STEP_CANCELED) |
         MASK(ST_TERMINATED) | MASK(ST_ERROR));
    (void)vr; (void)nvr; (void)order; (void)value;
    glue_log(&g->inst, fmi2Error, NULL, "fmi2GetRealOutputDerivatives: not provided by %s "
             "(maxOutputDerivativeOrder=\"0\")", g->inst.info->model_identifier);
    return fmi2Error;
}

/* ----------------------------------------------------------------- stepping */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    double t, h, end;
    fmi2Status s;
    unsigned long long n;
    int uniform;
    GLUE("fmi2DoStep", MASK(ST_STEP_COMPLETE));
    (void)noSetFMUStatePriorToCurrentPoint;
    t = currentCommunicationPoint;
    h = communicationStepSize;
    if (!(h > 0.0 && isfinite(h))) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2DoStep: communicationStepSize = %.17g must be > 0 and finite; "
                 "nothing changed", h);
        return fmi2Error;
    }
    if (!isfinite(t) || fabs(t - g->inst.time) > TIME_TOL * fmax(1.0, fabs(g->inst.time))) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2DoStep: currentCommunicationPoint = %.17g, but %s is at time "
                 "%.17g; nothing changed", t, g->inst.name, g->inst.time);
        return fmi2Error;
    }
    if (!isfinite(t + h)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2DoStep: currentCommunicationPoint + communicationStepSize = %.17g "
                 "is not finite; nothing changed", t + h);
        return fmi2Error;
    }
    if (g->inst.stop_time_defined &&
        t + h > g->inst.stop_time + TIME_TOL * fmax(1.0, fabs(g->inst.stop_time))) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2DoStep: the step to %.17g goes past the stop time %.17g "
                 "(fmi2SetupExperiment); nothing changed", t + h, g->inst.stop_time);
        return fmi2Error;
    }
    /* time as a step count while the step size is constant (t0 + n h, the float a counting master computes) */
    n = g->steps + 1;
    uniform = n == 1 || (g->uniform && h == g->last_h);
    end = uniform ? g->inst.start_time + (double)n * h : t + h;
    s = g->inst.info->backend->do_step(&g->inst, t, h);
    if (s == fmi2Discard) {
        g->last_step_status = fmi2Discard;
        g->inst.state = ST_STEP_FAILED;   /* the state is that of t: restore an FMU state to go on */
        return s;
    }
    if (s > fmi2Warning)
        return backend_status(g, s);
    g->steps = n;
    g->uniform = uniform;
    g->last_h = h;
    g->inst.time = g->inst.last_successful_time = end;
    g->last_step_status = s;
    return s;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    GLUE("fmi2CancelStep", MASK(ST_STEP_COMPLETE) | MASK(ST_STEP_FAILED) | MASK(ST_STEP_CANCELED) |
         MASK(ST_TERMINATED) | MASK(ST_INSTANTIATED) | MASK(ST_INITIALIZATION) | MASK(ST_ERROR));
    glue_log(&g->inst, fmi2Error, NULL, "fmi2CancelStep: no step is in progress (fmi2DoStep of %s is "
             "synchronous: it never returns fmi2Pending); nothing changed", g->inst.name);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    GLUE("fmi2GetStatus", STATUS_QUERY);
    if (value == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2GetStatus: value is NULL");
        return fmi2Error;
    }
    if (s == fmi2DoStepStatus) {
        if (g->last_step_status < 0) {
            glue_log(&g->inst, fmi2Discard, NULL, "fmi2GetStatus(fmi2DoStepStatus): no fmi2DoStep yet");
            return fmi2Discard;
        }
        *value = (fmi2Status)g->last_step_status;   /* the result of the last (synchronous) step */
        return fmi2OK;
    }
    glue_log(&g->inst, fmi2Discard, NULL, "fmi2GetStatus: status kind %d is not an fmi2Status kind (only "
             "fmi2DoStepStatus = 0 is)", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    GLUE("fmi2GetRealStatus", STATUS_QUERY);
    if (value == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2GetRealStatus: value is NULL");
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = g->inst.last_successful_time;
        return fmi2OK;
    }
    glue_log(&g->inst, fmi2Discard, NULL, "fmi2GetRealStatus: status kind %d is not a Real status kind (only "
             "fmi2LastSuccessfulTime = 2 is)", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    GLUE("fmi2GetIntegerStatus", STATUS_QUERY);
    (void)value;
    glue_log(&g->inst, fmi2Discard, NULL, "fmi2GetIntegerStatus: status kind %d: FMI 2.0 defines no Integer "
             "status", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    GLUE("fmi2GetBooleanStatus", STATUS_QUERY);
    if (value == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2GetBooleanStatus: value is NULL");
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        *value = fmi2False;               /* the slave never asks to end the simulation */
        return fmi2OK;
    }
    glue_log(&g->inst, fmi2Discard, NULL, "fmi2GetBooleanStatus: status kind %d is not a Boolean status kind "
             "(only fmi2Terminated = 3 is)", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    GLUE("fmi2GetStringStatus", STATUS_QUERY);
    (void)value;
    glue_log(&g->inst, fmi2Discard, NULL, "fmi2GetStringStatus: status kind %d: no status available "
             "(fmi2PendingStatus needs an asynchronous step, which %s never makes)", (int)s, g->inst.name);
    return fmi2Discard;
}
