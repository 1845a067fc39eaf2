/*
 * glue.h: the one interface between the generic FMI glue and what computes a unit.
 *
 * The glue (fmi2Functions.c or fmi3Functions.c, on glue_common.c) is written once for every unit. It owns
 * everything the standard asks of an FMU: the state machine, the checks of GUID, fmuType and
 * resource URI, value references, types and declared bounds, status semantics with the reason
 * logged, logger categories, and the framing of FMU states. It calls a Backend only for calls
 * that passed those checks, in a state where the standard allows them.
 *
 * Two backends exist, each written once:
 *   backend_model.c      a generated C model (config.h + model.c of one unit, made by the
 *                        project's code generator from the unit's Python equations);
 *   backend_pythonfmu.c  pythonfmu's library of a Python FMU, loaded and called through this
 *                        front (the interpreter's home set from the build, URIs normalised,
 *                        refusals mapped to fmi2Error).
 *
 * Per unit, a generated config.h defines MODEL_INFO (a ModelInfo: identifier, GUID, the
 * variable table) and names the backend. Nothing in this file knows a unit.
 */
#ifndef FMU_GLUE_H
#define FMU_GLUE_H

#include <stddef.h>
#include "fmi2Functions.h"

typedef enum { VT_REAL, VT_INTEGER, VT_BOOLEAN, VT_STRING } VarType;
typedef enum { CAUS_PARAMETER, CAUS_CALCULATED_PARAMETER, CAUS_INPUT, CAUS_OUTPUT, CAUS_LOCAL } Causality;
typedef enum { VAR_CONSTANT, VAR_FIXED, VAR_TUNABLE, VAR_DISCRETE, VAR_CONTINUOUS } Variability;

/* One variable of the model description, generated from the same declaration as the XML. */
typedef struct {
    const char *name;
    fmi2ValueReference vr;
    VarType type;
    Causality causality;
    Variability variability;
    double min, max;              /* declared bounds, inclusive as FMI declares them; -/+HUGE_VAL: none */
    int min_exclusive;            /* a bound the core needs (> min) that FMI cannot declare (no min= attribute) */
    int max_exclusive;
    int allow_inf;                /* a Real that may be +-inf; otherwise every Real must be finite */
    double start_real;            /* start values (the field of the variable's type) */
    int start_int;                /* Integer, or Boolean as 0/1 */
    const char *start_string;
    int index;                    /* position among the variables of its type (the backend's storage) */
} VarInfo;

typedef enum {
    ST_INSTANTIATED, ST_INITIALIZATION, ST_STEP_COMPLETE, ST_STEP_FAILED, ST_STEP_CANCELED,
    ST_TERMINATED, ST_ERROR, ST_FATAL
} GlueState;

typedef struct Instance Instance;
typedef struct Backend Backend;

typedef struct {
    const char *model_identifier;
    const char *guid;
    const VarInfo *vars;          /* ordered by value reference */
    size_t n_vars;
    size_t n_real, n_integer, n_boolean, n_string;
    const char *resource_marker;  /* a file that must exist in the resource directory ("" for none) */
    const Backend *backend;
} ModelInfo;

struct Instance {
    const ModelInfo *info;
    char *name;
    fmi2CallbackFunctions callbacks;   /* the host's, copied */
    int logging_on;
    unsigned log_categories;           /* bit mask over the categories of the model description */
    GlueState state;
    double start_time, stop_time, time, last_successful_time;
    int stop_time_defined;
    char *resource_dir;                /* decoded absolute path of the resource directory, no trailing slash */
    void *backend_data;                /* owned by the backend */
};

/* Log through the host's logger: category never NULL, the message printf-formatted. Logged whatever
 * the debug-logging setting when status >= fmi2Warning (the reason of a refusal must reach the host). */
void glue_log(Instance *inst, fmi2Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* Whether a value is legal for v (the field of v's type: `real` for a Real, `integer` for an Integer or a
 * Boolean (0/1), `string` for a String): finite unless allow_inf, within the declared bounds (exclusive where
 * flagged), a String not NULL, a Boolean 0 or 1. Returns 1 if it is; else 0 and the reason, naming the variable
 * and the value, in why (NUL-terminated, at most n bytes). The glue's setters use it; so does a backend that
 * restores values from an FMU state. */
int glue_check_value(const VarInfo *v, double real, int integer, const char *string, char *why, size_t n);

/* What computes a unit. Each function is called only after the glue's checks passed; a status
 * above fmi2Warning must have been explained with glue_log. vrs are checked: known, of the
 * function's type, settable (set) in the current state, values in bounds. */
struct Backend {
    fmi2Status (*instantiate)(Instance *inst, fmi2Type type, fmi2Boolean visible);
    void (*free_instance)(Instance *inst);
    fmi2Status (*setup_experiment)(Instance *inst, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                                   fmi2Real start_time, fmi2Boolean stop_time_defined, fmi2Real stop_time);
    fmi2Status (*enter_initialization_mode)(Instance *inst);
    fmi2Status (*exit_initialization_mode)(Instance *inst);
    fmi2Status (*terminate)(Instance *inst);
    fmi2Status (*reset)(Instance *inst);
    fmi2Status (*get_real)(Instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]);
    fmi2Status (*get_integer)(Instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]);
    fmi2Status (*get_boolean)(Instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]);
    fmi2Status (*get_string)(Instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]);
    fmi2Status (*set_real)(Instance *inst, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]);
    fmi2Status (*set_integer)(Instance *inst, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]);
    fmi2Status (*set_boolean)(Instance *inst, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]);
    fmi2Status (*set_string)(Instance *inst, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]);
    fmi2Status (*do_step)(Instance *inst, fmi2Real current_time, fmi2Real step_size);
    /* FMU state: an opaque payload of the backend; the glue frames it (magic, version, GUID, length,
     * checksum) and checks the frame before restore_state sees it. restore_state checks the content and
     * returns fmi2Error (logged) with the instance unchanged if it is not valid. */
    fmi2Status (*save_state)(Instance *inst, unsigned char **payload, size_t *size);
    fmi2Status (*restore_state)(Instance *inst, const unsigned char *payload, size_t size);
};

#endif
