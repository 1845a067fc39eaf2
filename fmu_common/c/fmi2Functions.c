/*
 * fmi2Functions.c: the generic FMI 2.0 co-simulation glue, one source for every unit.
 *
 * It exports every fmi2 function and holds what the standard asks of an FMU (docs/interface.md, "The C
 * glue"): the state machine of FMI 2.0 section 4.2.4, the checks of instanceName, fmuType, GUID and
 * resource location, value references, types, causality and variability, declared bounds, statuses with
 * the reason logged, the logger categories, and the framing of FMU states. What FMI 3.0 shares with it
 * (logging, the life cycle and the step, value checks, FMU states) is in glue_common.c. A unit's backend
 * (glue.h) is called only for calls that passed these checks. A refused call returns fmi2Error with a logged
 * reason naming the function and the state, changes nothing, and leaves the instance usable.
 *
 * The unit is given by config.h (MODEL_INFO, generated). Compiled with the project's flags; only the fmi2
 * functions are exported (-fvisibility=hidden).
 */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "glue_common.h"
#include "config.h"

#define GLUE_MAGIC 0x474C5545u            /* "GLUE": a live instance */

static const char *const STATE_NAMES[] = {
    "instantiated", "initialization mode", "step complete", "step failed", "step canceled", "terminated",
    "error", "fatal"
};

const GlueVersion glue_version = {
    .state_names = STATE_NAMES,
    .listed_states = STATE_NAMES,
    .boolean_values = "fmi2True = 1 or fmi2False = 0",
    .fixed_parameter = "a fixed parameter: it can be set only before fmi2ExitInitializationMode",
    .setup_function = "fmi2SetupExperiment",
    .state_argument = "FMUstate",
    .size_function = "fmi2SerializedFMUstateSize",
    .token_name = "GUID",
    .glue_name = "",
    .saved_magic = 0x53415645u,           /* "SAVE": a live FMU state */
    .state_magic = {'F', 'M', 'U', 'S', 'T', 'A', 'T', 'E'},
    .max_step_status = fmi2Pending,
    .detailed_flags = 0,
};

/* ----------------------------------------------------------------- the instance */
typedef GlueCore Glue;
typedef GlueSaved SavedState;

#define MASK(s) GLUE_MASK(s)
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

void glue_emit(Instance *inst, int status, const char *category, const char *text, int from_backend)
{
    (void)from_backend;                   /* the backend speaks FMI 2.0 */
    host_log(&inst->callbacks, inst->name, (fmi2Status)status, category, text);
}

/* The instance behind c, or NULL (nothing can be logged then). */
static Glue *glue_of(fmi2Component c)
{
    Glue *g = (Glue *)c;
    return (g != NULL && g->magic == GLUE_MAGIC) ? g : NULL;
}

#define GLUE(fn, mask) \
    Glue *g = glue_of(c); \
    if (g == NULL) \
        return fmi2Error; \
    if (!glue_allowed(&g->inst, fn, mask)) \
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
    GLUE("fmi2SetDebugLogging", ANY_LIVE);
    if (loggingOn != fmi2True && loggingOn != fmi2False) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetDebugLogging: loggingOn = %d is not fmi2True or fmi2False",
                 (int)loggingOn);
        return fmi2Error;
    }
    return glue_set_debug_logging(&g->inst, "fmi2SetDebugLogging", loggingOn, nCategories, categories) ? fmi2OK
                                                                                                        : fmi2Error;
}

/* ----------------------------------------------------------------- instantiation */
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
    dir = glue_uri_path(fmuResourceLocation, why, sizeof why);
    if (dir == NULL)
        REFUSE("fmi2Instantiate: fmuResourceLocation \"%.500s\" is refused: %s; not instantiated",
               fmuResourceLocation, why);
    if (!glue_is_directory(dir))
        REFUSE("fmi2Instantiate: fmuResourceLocation \"%.500s\": the directory %.500s does not exist; not "
               "instantiated", fmuResourceLocation, dir);
    if (!glue_has_marker(info, dir))
        REFUSE("fmi2Instantiate: fmuResourceLocation \"%.500s\" is not the resources directory of %s (no "
               "file %s in it; another FMU's?); not instantiated", fmuResourceLocation,
               info->model_identifier, info->resource_marker);
    g = (Glue *)calloc(1, sizeof *g);
    if (g == NULL || !glue_init(g, GLUE_MAGIC, info, instanceName, loggingOn == fmi2True, dir)) {
        free(g);
        REFUSE("fmi2Instantiate: out of memory; not instantiated");
    }
#undef REFUSE
    g->inst.callbacks = *functions;
    if (!glue_instantiate(g, fmuType, visible))
        return NULL;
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
    glue_free(g);
}

/* ----------------------------------------------------------------- life cycle */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    GLUE("fmi2SetupExperiment", MASK(ST_INSTANTIATED));
    return (fmi2Status)glue_setup_experiment(g, "fmi2SetupExperiment", toleranceDefined, tolerance, startTime,
                                             stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    GLUE("fmi2EnterInitializationMode", MASK(ST_INSTANTIATED));
    return (fmi2Status)glue_enter_initialization(g);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    GLUE("fmi2ExitInitializationMode", MASK(ST_INITIALIZATION));
    return (fmi2Status)glue_exit_initialization(g);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    GLUE("fmi2Terminate", MASK(ST_STEP_COMPLETE) | MASK(ST_STEP_FAILED));
    return (fmi2Status)glue_terminate(g);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    GLUE("fmi2Reset", ANY_LIVE);
    return (fmi2Status)glue_reset(g);
}

/* ----------------------------------------------------------------- values */
static const char *const A_TYPE[] = {"a Real", "an Integer", "a Boolean", "a String"};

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
        problem = glue_not_settable(&g->inst, v);
        if (problem != NULL) {
            glue_log(&g->inst, fmi2Error, NULL, "%s: %s (value reference %u, %s, %s) is %s (now in %s); nothing set",
                     fn, v->name, (unsigned)vr[i], glue_causality_names[v->causality], glue_variability_names[v->variability],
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
        return (fmi2Status)glue_status(&g->inst, g->inst.info->backend->call(&g->inst, vr, nvr, value)); \
    }

#define SETTER(fn, T, VT, call) \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const T value[]) \
    { \
        GLUE(#fn, SETTABLE); \
        if (!check_vrs(g, #fn, VT, vr, nvr, value, 1)) \
            return fmi2Error; \
        if (nvr == 0) \
            return fmi2OK; \
        return (fmi2Status)glue_status(&g->inst, g->inst.info->backend->call(&g->inst, vr, nvr, value)); \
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
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    SavedState *s;
    fmi2Status st;
    GLUE("fmi2GetFMUstate", ANY_LIVE);
    if (FMUstate == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    s = (SavedState *)*FMUstate;
    if (s != NULL && !glue_owns(g, s)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2GetFMUstate: *FMUstate = %p is not a state of %s that is still "
                 "allocated (pass NULL for a new state); nothing changed", (void *)s, g->inst.name);
        return fmi2Error;
    }
    st = (fmi2Status)glue_get_state(g, "fmi2GetFMUstate", &s);
    if (st <= fmi2Warning)
        *FMUstate = s;
    return st;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    SavedState *s = (SavedState *)FMUstate;
    GLUE("fmi2SetFMUstate", ANY_LIVE);
    if (s == NULL || !glue_owns(g, s)) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2SetFMUstate: %p is not an FMU state of %s (one from "
                 "fmi2GetFMUstate or fmi2DeSerializeFMUstate of this instance, not yet freed); nothing changed",
                 (void *)s, g->inst.name);
        return fmi2Error;
    }
    return (fmi2Status)glue_set_state(g, "fmi2SetFMUstate", s);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    GLUE("fmi2FreeFMUstate", ANY_LIVE);
    return (fmi2Status)glue_free_state(g, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    GLUE("fmi2SerializedFMUstateSize", ANY_LIVE);
    return (fmi2Status)glue_serialized_size(g, "fmi2SerializedFMUstateSize", (SavedState *)FMUstate,
                                            g->inst.info->guid, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    GLUE("fmi2SerializeFMUstate", ANY_LIVE);
    return (fmi2Status)glue_serialize(g, "fmi2SerializeFMUstate", (SavedState *)FMUstate, g->inst.info->guid,
                                      (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    SavedState *reuse, *s = NULL;
    fmi2Status st;
    GLUE("fmi2DeSerializeFMUstate", ANY_LIVE);
    if (FMUstate == NULL) {
        glue_log(&g->inst, fmi2Error, NULL, "fmi2DeSerializeFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    /* a live state of this instance in *FMUstate is reused; anything else there is not read: a new state */
    reuse = *FMUstate != NULL && glue_owns(g, (SavedState *)*FMUstate) ? (SavedState *)*FMUstate : NULL;
    st = (fmi2Status)glue_deserialize(g, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                                      g->inst.info->guid, reuse, &s);
    if (st <= fmi2Warning)
        *FMUstate = s;
    return st;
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
    GLUE("fmi2DoStep", MASK(ST_STEP_COMPLETE));
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)glue_do_step(g, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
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
