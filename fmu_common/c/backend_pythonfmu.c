/*
 * backend_pythonfmu.c: the Backend (glue.h) of a Python FMU, pythonfmu 0.7's library behind the glue.
 *
 * The FMU's binaries/linux64/<model>.so is the glue (fmi2Functions.c) with this backend; pythonfmu's
 * own library lies beside it as <model>_pythonfmu.so and is loaded by this file (never by the host).
 * The glue has already checked every call (state machine, GUID, fmuType, resource URI, value
 * references, types, bounds); this file adds what pythonfmu's library needs to be safe:
 *
 * - the interpreter. pythonfmu calls Py_Initialize() only if Py_IsInitialized() is false, and
 *   Py_Initialize() takes its home from the first `python3` on PATH. In a host without Python this
 *   backend initialises CPython first, from a PyConfig whose home and program name are the build's
 *   (pyfront.h, written by arm_app/build.py), ignoring PYTHON* variables and installing no signal
 *   handler: PATH and the host's environment do not matter, and nothing in them is changed. The
 *   GIL is then released (pythonfmu takes it with PyGILState_Ensure in every call). In a Python
 *   host (the same libpython already initialised) nothing is done. The interpreter is never
 *   finalised: the process's exit ends it.
 * - the library. pythonfmu's library is opened with RTLD_LOCAL | RTLD_NODELETE after libpython has
 *   been made global (its Python symbols are resolved in the global scope), and its
 *   finalizePythonInterpreter() is registered with atexit() right after, so that it runs before the
 *   destructor of pythonfmu's static std::shared_ptr<PyState>. Without it that destructor releases
 *   the PyState, and pythonfmu's own __attribute__((destructor)) then assigns to the destroyed
 *   pointer and releases it again ("free(): corrupted unsorted chunks", exit 134).
 * - the resource location. The glue decodes every RFC 8089 form; pythonfmu strips "file://" and
 *   turns "%20" into a space, so it gets "file://" + the decoded path. Its findClass() returns NULL
 *   without a Python error when the slave module cannot be read, and the NULL class is then called
 *   (a segfault): the module named by slavemodule.txt is checked here first, and must be this FMU's.
 * - the logger. pythonfmu is given callbacks of this file: the trampoline forwards every message to
 *   the host through glue_log (never a NULL category) and records the worst status logged during the
 *   current call. A Python slave can only return OK, Discard or Fatal, so a refusal it logged at
 *   fmi2Error makes the call return fmi2Error.
 * - fmi2Fatal. pythonfmu releases the instance's Python objects when an exception escapes, and any
 *   later call on it (fmi2FreeInstance included) uses freed memory: after fmi2Fatal this backend
 *   never calls pythonfmu on that instance again (it is leaked, not freed).
 * - FMU states. save_state serialises a fresh pythonfmu state and frees it at once (nothing of
 *   pythonfmu's is kept or reused); restore_state deserialises, sets and frees one.
 */
#define _GNU_SOURCE
#include <Python.h>

#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2FunctionTypes.h"
#include "glue.h"
#include "pyfront.h"

#ifndef PYFRONT_LIBPYTHON
#error "pyfront.h must define PYFRONT_LIBPYTHON, PYFRONT_HOME, PYFRONT_PROGRAM, PYFRONT_STDLIB, PYFRONT_MODULE"
#endif

/* ------------------------------------------------------------------ pythonfmu's library */

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization_mode;
    fmi2ExitInitializationModeTYPE *exit_initialization_mode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *get_real;
    fmi2GetIntegerTYPE *get_integer;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2GetStringTYPE *get_string;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_fmu_state;
    fmi2SetFMUstateTYPE *set_fmu_state;
    fmi2FreeFMUstateTYPE *free_fmu_state;
    fmi2SerializedFMUstateSizeTYPE *serialized_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
} PythonFmu;

static PythonFmu lib;
static int loaded;                      /* 1: lib is complete */
static char load_error[3 * PATH_MAX + 512];           /* why the interpreter or the library is unusable ("" if it is not) */
static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;

/* libpython global before anything loads an extension module (numpy's, ctypes') or pythonfmu's
 * library: they resolve their Python symbols in the global scope only. */
__attribute__((constructor)) static void pyfront_load(void)
{
    if (dlopen(PYFRONT_LIBPYTHON, RTLD_NOW | RTLD_NOLOAD | RTLD_GLOBAL) == NULL) {
        snprintf(load_error, sizeof load_error, "cannot make %s global: %s", PYFRONT_LIBPYTHON, dlerror());
    }
}

/* The directory of this library (the FMU's binaries/<platform>), without a trailing slash. */
static int own_directory(char *out, size_t size)
{
    Dl_info info;
    if (dladdr((void *)own_directory, &info) == 0 || info.dli_fname == NULL) {
        return 0;
    }
    char *real = realpath(info.dli_fname, NULL);
    const char *path = real ? real : info.dli_fname;
    const char *slash = strrchr(path, '/');
    size_t n = slash ? (size_t)(slash - path) : 0;
    int ok = n > 0 && n < size;
    if (ok) {
        memcpy(out, path, n);
        out[n] = '\0';
    }
    free(real);
    return ok;
}

static int start_interpreter(void)
{
    if (Py_IsInitialized()) {
        return 1;                       /* a Python host: its interpreter runs pythonfmu */
    }
    char probe[PATH_MAX];
    snprintf(probe, sizeof probe, "%s/os.py", PYFRONT_STDLIB);
    if (access(probe, R_OK) != 0) {
        snprintf(load_error, sizeof load_error,
                 "this FMU needs CPython %s with its standard library at %s (the Python that built it), "
                 "and %s cannot be read: see the FMU's documentation (docs/export.md)",
                 PY_VERSION, PYFRONT_STDLIB, probe);
        return 0;
    }
    PyConfig config;
    PyConfig_InitPythonConfig(&config);
    config.install_signal_handlers = 0;  /* the host's signals stay the host's */
    config.parse_argv = 0;
    config.use_environment = 0;          /* PYTHONHOME, PYTHONPATH, ... of the host's environment are ignored */
    PyStatus status = PyConfig_SetBytesString(&config, &config.home, PYFRONT_HOME);
    if (!PyStatus_Exception(status)) {
        status = PyConfig_SetBytesString(&config, &config.program_name, PYFRONT_PROGRAM);
    }
    if (!PyStatus_Exception(status)) {
        status = Py_InitializeFromConfig(&config);
    }
    PyConfig_Clear(&config);
    if (PyStatus_Exception(status)) {
        snprintf(load_error, sizeof load_error, "CPython %s (home %s) did not start: %s%s%s", PY_VERSION,
                 PYFRONT_HOME, status.func ? status.func : "", status.func ? ": " : "",
                 status.err_msg ? status.err_msg : "exit requested");
        return 0;
    }
    PyEval_SaveThread();                 /* release the GIL: pythonfmu takes it in every call */
    return 1;
}

#define LOAD(field, symbol)                                                                            \
    do {                                                                                               \
        *(void **)(&lib.field) = dlsym(handle, symbol);                                                \
        if (lib.field == NULL) {                                                                       \
            snprintf(load_error, sizeof load_error, "%s has no %s", path, symbol);                     \
            return 0;                                                                                  \
        }                                                                                              \
    } while (0)

static int open_library(void)
{
    char dir[PATH_MAX], path[PATH_MAX + 64];
    if (!own_directory(dir, sizeof dir)) {
        snprintf(load_error, sizeof load_error, "cannot find the directory of the FMU's library (dladdr)");
        return 0;
    }
    snprintf(path, sizeof path, "%s/%s_pythonfmu.so", dir, PYFRONT_MODEL);
    void *handle = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (handle == NULL) {
        snprintf(load_error, sizeof load_error, "cannot load pythonfmu's library: %s", dlerror());
        return 0;
    }
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(free_instance, "fmi2FreeInstance");
    LOAD(setup_experiment, "fmi2SetupExperiment");
    LOAD(enter_initialization_mode, "fmi2EnterInitializationMode");
    LOAD(exit_initialization_mode, "fmi2ExitInitializationMode");
    LOAD(terminate, "fmi2Terminate");
    LOAD(reset, "fmi2Reset");
    LOAD(get_real, "fmi2GetReal");
    LOAD(get_integer, "fmi2GetInteger");
    LOAD(get_boolean, "fmi2GetBoolean");
    LOAD(get_string, "fmi2GetString");
    LOAD(set_real, "fmi2SetReal");
    LOAD(set_integer, "fmi2SetInteger");
    LOAD(set_boolean, "fmi2SetBoolean");
    LOAD(set_string, "fmi2SetString");
    LOAD(do_step, "fmi2DoStep");
    LOAD(get_fmu_state, "fmi2GetFMUstate");
    LOAD(set_fmu_state, "fmi2SetFMUstate");
    LOAD(free_fmu_state, "fmi2FreeFMUstate");
    LOAD(serialized_size, "fmi2SerializedFMUstateSize");
    LOAD(serialize, "fmi2SerializeFMUstate");
    LOAD(deserialize, "fmi2DeSerializeFMUstate");
    void (*finalize)(void);
    *(void **)(&finalize) = dlsym(handle, "finalizePythonInterpreter");
    if (finalize == NULL) {
        snprintf(load_error, sizeof load_error, "%s has no finalizePythonInterpreter", path);
        return 0;
    }
    if (atexit(finalize) != 0) {
        snprintf(load_error, sizeof load_error, "atexit refused pythonfmu's finalizePythonInterpreter");
        return 0;
    }
    return 1;
}

/* The interpreter and pythonfmu's library, once per process; 0 (load_error says why) if unusable. */
static int ensure_loaded(void)
{
    pthread_mutex_lock(&load_lock);
    if (!loaded && load_error[0] == '\0') {
        loaded = start_interpreter() && open_library();
    }
    int ok = loaded;
    pthread_mutex_unlock(&load_lock);
    return ok;
}

/* ------------------------------------------------------------------ one instance */

typedef struct {
    Instance *inst;
    fmi2CallbackFunctions callbacks;    /* given to pythonfmu: the trampoline, this struct as environment */
    fmi2Component component;            /* pythonfmu's */
    fmi2Status worst;                   /* the worst status the slave logged during the current call */
    int dead;                           /* pythonfmu answered fmi2Fatal: never call it on this instance again */
} PyFront;

static const char *default_category(fmi2Status status)
{
    switch (status) {
    case fmi2OK: return "logAll";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logStatusPending";
    }
}

/* pythonfmu's messages and the slave's (fmu_common.slave.HostLogger) are printf formats without
 * arguments: the slave escapes '%' as "%%", pythonfmu does not escape. The message is therefore
 * never used as a format: "%%" becomes '%' and every other character is kept. */
static void trampoline(fmi2ComponentEnvironment env, fmi2String instance_name, fmi2Status status,
                       fmi2String category, fmi2String message, ...)
{
    (void)instance_name;
    PyFront *pf = (PyFront *)env;
    if (pf == NULL) {
        return;
    }
    if (status > pf->worst && status <= fmi2Fatal) {
        pf->worst = status;
    }
    const char *m = message ? message : "";
    size_t n = strlen(m);
    char *text = malloc(n + 1);
    if (text == NULL) {
        glue_log(pf->inst, status, default_category(status), "%s", m);
        return;
    }
    size_t j = 0;
    for (size_t i = 0; i < n; i++) {
        text[j++] = m[i];
        if (m[i] == '%' && m[i + 1] == '%') {
            i++;
        }
    }
    text[j] = '\0';
    glue_log(pf->inst, status, (category && category[0]) ? category : default_category(status), "%s", text);
    free(text);
}

/* The status of a forwarded call: pythonfmu's, raised to fmi2Error when the slave logged an error. */
static fmi2Status outcome(PyFront *pf, fmi2Status status, const char *call)
{
    if (status == fmi2Fatal) {
        pf->dead = 1;
        if (pf->worst < fmi2Error) {
            glue_log(pf->inst, fmi2Fatal, "logStatusFatal", "%s: pythonfmu answered fmi2Fatal", call);
        }
        return fmi2Fatal;
    }
    if (pf->worst >= fmi2Error && status < fmi2Error) {
        return fmi2Error;
    }
    if (status == fmi2Error && pf->worst < fmi2Error) {
        glue_log(pf->inst, fmi2Error, "logStatusError", "%s: pythonfmu answered fmi2Error", call);
    }
    if (pf->worst == fmi2Warning && status == fmi2OK) {
        return fmi2Warning;
    }
    return status;
}

static PyFront *front(Instance *inst)
{
    return (PyFront *)inst->backend_data;
}

/* Start a forwarded call; NULL (logged) if pythonfmu can no longer be called on this instance. */
static PyFront *begin(Instance *inst, const char *call)
{
    PyFront *pf = front(inst);
    if (pf == NULL || pf->dead || pf->component == NULL) {
        glue_log(inst, fmi2Error, "logStatusError",
                 "%s: the Python slave of %s failed fatally before; only fmi2FreeInstance is possible", call,
                 inst->name);
        return NULL;
    }
    pf->worst = fmi2OK;
    return pf;
}

#define FORWARD(call, expr)                                                                            \
    PyFront *pf = begin(inst, call);                                                                   \
    if (pf == NULL) {                                                                                  \
        return fmi2Error;                                                                              \
    }                                                                                                  \
    return outcome(pf, (expr), call)

/* The slave module named by <resources>/slavemodule.txt, checked to be this FMU's and readable. */
static int check_resources(Instance *inst)
{
    const char *dir = inst->resource_dir;
    if (strstr(dir, "%20") != NULL) {
        glue_log(inst, fmi2Error, "logStatusError",
                 "fmi2Instantiate: the resource directory %s contains \"%%20\", which pythonfmu 0.7 turns into a "
                 "space: move the FMU to a directory without it", dir);
        return 0;
    }
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/slavemodule.txt", dir);
    FILE *f = fopen(path, "r");
    char module[256] = "";
    if (f == NULL || fgets(module, sizeof module, f) == NULL) {
        if (f) {
            fclose(f);
        }
        glue_log(inst, fmi2Error, "logStatusError",
                 "fmi2Instantiate: %s cannot be read: %s is not the resource directory of a Python FMU", path, dir);
        return 0;
    }
    fclose(f);
    module[strcspn(module, "\r\n")] = '\0';
    if (strcmp(module, PYFRONT_MODULE) != 0) {
        glue_log(inst, fmi2Error, "logStatusError",
                 "fmi2Instantiate: %s holds the Python slave '%s', not %s's '%s': the resources of another FMU",
                 dir, module, inst->info->model_identifier, PYFRONT_MODULE);
        return 0;
    }
    snprintf(path, sizeof path, "%s/%s.py", dir, module);
    if (access(path, R_OK) != 0) {
        glue_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: the slave script %s cannot be read", path);
        return 0;
    }
    return 1;
}

static fmi2Status py_instantiate(Instance *inst, fmi2Type type, fmi2Boolean visible)
{
    (void)type;                          /* the glue accepts fmi2CoSimulation only */
    if (!ensure_loaded()) {
        glue_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: %s", load_error);
        return fmi2Error;
    }
    if (!check_resources(inst)) {
        return fmi2Error;
    }
    PyFront *pf = calloc(1, sizeof *pf);
    size_t n = strlen(inst->resource_dir);
    char *uri = malloc(n + 8);
    if (pf == NULL || uri == NULL) {
        free(pf);
        free(uri);
        glue_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        return fmi2Error;
    }
    memcpy(uri, "file://", 7);
    memcpy(uri + 7, inst->resource_dir, n + 1);
    pf->inst = inst;
    pf->callbacks.logger = trampoline;
    pf->callbacks.allocateMemory = inst->callbacks.allocateMemory;
    pf->callbacks.freeMemory = inst->callbacks.freeMemory;
    pf->callbacks.stepFinished = NULL;
    pf->callbacks.componentEnvironment = pf;
    inst->backend_data = pf;
    /* loggingOn: every message of pythonfmu reaches the trampoline; the glue filters debug messages */
    pf->component = lib.instantiate(inst->name, fmi2CoSimulation, inst->info->guid, uri, &pf->callbacks,
                                    visible, fmi2True);
    free(uri);
    if (pf->component == NULL) {
        if (pf->worst < fmi2Error) {
            glue_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: pythonfmu could not instantiate %s",
                     inst->info->model_identifier);
        }
        inst->backend_data = NULL;
        free(pf);
        return fmi2Error;
    }
    if (pf->worst >= fmi2Error) {        /* the slave refused something while it was created */
        lib.free_instance(pf->component);
        inst->backend_data = NULL;
        free(pf);
        return fmi2Error;
    }
    return fmi2OK;
}

static void py_free_instance(Instance *inst)
{
    PyFront *pf = front(inst);
    if (pf == NULL) {
        return;
    }
    if (!pf->dead && pf->component != NULL) {
        pf->worst = fmi2OK;
        lib.free_instance(pf->component);
        free(pf);
    }
    /* after fmi2Fatal pythonfmu's component and its logger (which points at pf) are leaked on purpose */
    inst->backend_data = NULL;
}

static fmi2Status py_setup_experiment(Instance *inst, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                                      fmi2Real start_time, fmi2Boolean stop_time_defined, fmi2Real stop_time)
{
    FORWARD("fmi2SetupExperiment", lib.setup_experiment(pf->component, tolerance_defined, tolerance, start_time,
                                                        stop_time_defined, stop_time));
}

static fmi2Status py_enter_initialization_mode(Instance *inst)
{
    FORWARD("fmi2EnterInitializationMode", lib.enter_initialization_mode(pf->component));
}

static fmi2Status py_exit_initialization_mode(Instance *inst)
{
    FORWARD("fmi2ExitInitializationMode", lib.exit_initialization_mode(pf->component));
}

static fmi2Status py_terminate(Instance *inst)
{
    FORWARD("fmi2Terminate", lib.terminate(pf->component));
}

static fmi2Status py_reset(Instance *inst)
{
    FORWARD("fmi2Reset", lib.reset(pf->component));
}

static fmi2Status py_get_real(Instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    FORWARD("fmi2GetReal", lib.get_real(pf->component, vr, nvr, value));
}

static fmi2Status py_get_integer(Instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    FORWARD("fmi2GetInteger", lib.get_integer(pf->component, vr, nvr, value));
}

static fmi2Status py_get_boolean(Instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    FORWARD("fmi2GetBoolean", lib.get_boolean(pf->component, vr, nvr, value));
}

static fmi2Status py_get_string(Instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    FORWARD("fmi2GetString", lib.get_string(pf->component, vr, nvr, value));
}

static fmi2Status py_set_real(Instance *inst, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    FORWARD("fmi2SetReal", lib.set_real(pf->component, vr, nvr, value));
}

static fmi2Status py_set_integer(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[])
{
    FORWARD("fmi2SetInteger", lib.set_integer(pf->component, vr, nvr, value));
}

static fmi2Status py_set_boolean(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[])
{
    FORWARD("fmi2SetBoolean", lib.set_boolean(pf->component, vr, nvr, value));
}

static fmi2Status py_set_string(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[])
{
    FORWARD("fmi2SetString", lib.set_string(pf->component, vr, nvr, value));
}

static fmi2Status py_do_step(Instance *inst, fmi2Real current_time, fmi2Real step_size)
{
    FORWARD("fmi2DoStep", lib.do_step(pf->component, current_time, step_size, fmi2False));
}

/* pythonfmu's state of the slave now, serialised into a malloc'd payload; pythonfmu's state is freed. */
static fmi2Status py_save_state(Instance *inst, unsigned char **payload, size_t *size)
{
    *payload = NULL;
    *size = 0;
    PyFront *pf = begin(inst, "fmi2GetFMUstate");
    if (pf == NULL) {
        return fmi2Error;
    }
    fmi2FMUstate state = NULL;
    fmi2Status status = outcome(pf, lib.get_fmu_state(pf->component, &state), "fmi2GetFMUstate");
    if (status > fmi2Warning || state == NULL) {
        if (state != NULL && !pf->dead) {
            lib.free_fmu_state(pf->component, &state);
        }
        if (status <= fmi2Warning) {
            glue_log(inst, fmi2Error, "logStatusError", "fmi2GetFMUstate: pythonfmu returned no state");
        }
        return status > fmi2Warning ? status : fmi2Error;
    }
    size_t n = 0;
    status = outcome(pf, lib.serialized_size(pf->component, state, &n), "fmi2SerializedFMUstateSize");
    unsigned char *bytes = NULL;
    if (status <= fmi2Warning) {
        bytes = malloc(n ? n : 1);
        if (bytes == NULL) {
            glue_log(inst, fmi2Error, "logStatusError", "fmi2GetFMUstate: out of memory for %zu bytes", n);
            status = fmi2Error;
        } else {
            status = outcome(pf, lib.serialize(pf->component, state, (fmi2Byte *)bytes, n), "fmi2SerializeFMUstate");
        }
    }
    if (!pf->dead) {
        lib.free_fmu_state(pf->component, &state);
    }
    if (status > fmi2Warning) {
        free(bytes);
        return status;
    }
    *payload = bytes;
    *size = n;
    return status;
}

/* Deserialise the payload into a pythonfmu state, set it (the slave checks it in full and changes
 * nothing if it refuses it) and free it. */
static fmi2Status py_restore_state(Instance *inst, const unsigned char *payload, size_t size)
{
    PyFront *pf = begin(inst, "fmi2SetFMUstate");
    if (pf == NULL) {
        return fmi2Error;
    }
    fmi2FMUstate state = NULL;
    fmi2Status status = outcome(pf, lib.deserialize(pf->component, (const fmi2Byte *)payload, size, &state),
                                "fmi2DeSerializeFMUstate");
    if (status <= fmi2Warning && state == NULL) {
        glue_log(inst, fmi2Error, "logStatusError", "fmi2SetFMUstate: pythonfmu deserialised no state");
        status = fmi2Error;
    }
    if (status <= fmi2Warning) {
        status = outcome(pf, lib.set_fmu_state(pf->component, state), "fmi2SetFMUstate");
    }
    if (state != NULL && !pf->dead) {
        lib.free_fmu_state(pf->component, &state);
    }
    return status;
}

const Backend pythonfmu_backend = {
    py_instantiate, py_free_instance, py_setup_experiment, py_enter_initialization_mode,
    py_exit_initialization_mode, py_terminate, py_reset, py_get_real, py_get_integer, py_get_boolean,
    py_get_string, py_set_real, py_set_integer, py_set_boolean, py_set_string, py_do_step, py_save_state,
    py_restore_state,
};
