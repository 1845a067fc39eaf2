/*
 * glue_common.h: what the FMI 2.0 glue (fmi2Functions.c) and the FMI 3.0 glue (fmi3Functions.c) share,
 * implemented once in glue_common.c.
 *
 * Both glues keep the same instance (GlueCore), the same state machine states (GlueState of glue.h), the same
 * checks of values, step sizes and times, and FMU states framed the same way (magic, format version, model
 * identifier, GUID or instantiation token, length, FNV-1a 64 checksum). What differs between the versions (the
 * names of functions, states and arguments in the messages, the magic numbers) is in a GlueVersion that each
 * version's file defines as `glue_version`, with `glue_emit`, which hands a message to the host's logger.
 * Every C FMU compiles this file with exactly one of the two glues.
 */
#ifndef FMU_GLUE_COMMON_H
#define FMU_GLUE_COMMON_H

#include <stdarg.h>
#include <stddef.h>
#include "glue.h"

/* The logger categories of the model descriptions (fmu_common/cfmu.py and cfmu3.py write the same list). */
extern const char *const glue_categories[];
#define GLUE_N_CATEGORIES 5
#define GLUE_CAT_ALL 4

#define GLUE_MASK(s) (1u << (s))
#define GLUE_TIME_TOL 1e-9                /* relative tolerance of currentCommunicationPoint and the stop time */
#define GLUE_FORMAT_VERSION 1u            /* of the serialised FMU state */

/* What differs between the FMI 2.0 and the FMI 3.0 glue, for the shared code. */
typedef struct {
    const char *const *state_names;       /* GlueState -> its name in messages */
    const char *const *listed_states;     /* GlueState -> its name in "allowed in" lists; NULL: never listed */
    const char *boolean_values;           /* the legal Boolean values, in the refusal of another */
    const char *fixed_parameter;          /* why a fixed parameter cannot be set after initialization */
    const char *setup_function;           /* the function that sets the stop time */
    const char *state_argument;           /* the name of the FMU state argument ("FMUstate", "FMUState") */
    const char *size_function;            /* the function that gives a serialised state's size */
    const char *token_name;               /* what identifies the FMU besides its model identifier ("GUID") */
    const char *glue_name;                /* in the refusal of bytes that are no serialised state ("", "FMI 3.0 ") */
    unsigned saved_magic;                 /* of a live FMU state */
    unsigned char state_magic[8];         /* of a serialised FMU state */
    int max_step_status;                  /* the largest status a step can have had */
    int detailed_flags;                   /* a refused state's flags are named with their values */
} GlueVersion;

extern const GlueVersion glue_version;

/* Hands the formatted text of a message to the host; from_backend: a message of the backend (glue_log), which
 * names the FMI 2.0 functions it was written for. Defined by each version's file. */
void glue_emit(Instance *inst, int status, const char *category, const char *text, int from_backend);

typedef struct GlueSaved GlueSaved;

/* The instance of either glue: first in its Glue (Instance first in it: what the backend sees). */
typedef struct {
    Instance inst;
    unsigned magic;
    unsigned long long steps;             /* steps since the exit of initialization mode */
    double last_h;                        /* the last step size */
    int uniform;                          /* every step so far had the size last_h: time = start + steps * h */
    int last_step_status;                 /* of the last step (-1: none yet) */
    GlueSaved *saved;                     /* the FMU states of this instance not yet freed */
} GlueCore;

struct GlueSaved {
    unsigned magic;
    GlueCore *owner;
    GlueSaved *next;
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

/* ----------------------------------------------------------------- logging */
/* A message of the glue itself (glue_log is the backend's): filtered by the debug-logging setting below
 * Warning, formatted, and handed to glue_emit. */
void glue_say(Instance *inst, int status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* fn's debug-logging call (loggingOn already 0 or 1): 1, or 0 after logging why (nothing changed). */
int glue_set_debug_logging(Instance *inst, const char *fn, int logging_on, size_t n, const char *const categories[]);

/* Whether fn may be called in the instance's state (mask over GlueState); logs the refusal. */
int glue_allowed(Instance *inst, const char *fn, unsigned mask);

/* The status of a backend call: Fatal makes the instance fatal; anything else leaves the state. */
int glue_status(Instance *inst, int status);

/* ----------------------------------------------------------------- instantiation */
/* The absolute path of the file URI `uri` (RFC 8089: file:/p, file:///p, file://localhost/p, percent-encoded;
 * on Windows also file:///C:/p), no trailing slash, in a new string; NULL and the reason in why if it is not one. */
char *glue_uri_path(const char *uri, char *why, size_t n);
/* Whether p is an absolute native path. */
int glue_is_absolute(const char *p);
int glue_is_directory(const char *path);
/* Whether the resources directory dir holds the FMU's resource marker (1 too if it has none). */
int glue_has_marker(const ModelInfo *info, const char *dir);
/* A new instance g (zeroed, the version's Glue) set up: name copied, info, the logging setting, the resources
 * directory dir (then owned by g); 0 if out of memory (nothing allocated). */
int glue_init(GlueCore *g, unsigned magic, const ModelInfo *info, const char *name, int logging_on, char *dir);
/* The backend's part of instantiating g; 0 if it refused (it said why): g, its name and its dir are freed. */
int glue_instantiate(GlueCore *g, int fmu_type, int visible);
/* Frees the backend's and the glue's parts of g, and g. */
void glue_free(GlueCore *g);

/* ----------------------------------------------------------------- life cycle */
int glue_setup_experiment(GlueCore *g, const char *fn, int tolerance_defined, double tolerance, double start_time,
                          int stop_time_defined, double stop_time);
int glue_enter_initialization(GlueCore *g);
int glue_exit_initialization(GlueCore *g);
int glue_terminate(GlueCore *g);
int glue_reset(GlueCore *g);
/* fn's step from t by h: checked, computed by the backend, the time advanced (t0 + n h while the step size is
 * constant). A discarded step leaves the time and enters ST_STEP_FAILED. */
int glue_do_step(GlueCore *g, const char *fn, double t, double h);

/* ----------------------------------------------------------------- values */
extern const char *const glue_causality_names[];
extern const char *const glue_variability_names[];
/* Why the scalar v cannot be set now, or NULL. */
const char *glue_not_settable(const Instance *inst, const VarInfo *v);

/* ----------------------------------------------------------------- FMU state */
/* Whether s is a live state of g (only such a pointer is ever dereferenced). */
int glue_owns(const GlueCore *g, const GlueSaved *s);
void glue_free_saved_states(GlueCore *g);
/* fn: the state of g into *target (a live state of g, reused, or NULL: a new one). */
int glue_get_state(GlueCore *g, const char *fn, GlueSaved **target);
/* fn: g restored to s (a live state of g), or nothing changed. */
int glue_set_state(GlueCore *g, const char *fn, GlueSaved *s);
/* fn: frees *state (NULL: nothing to free). */
int glue_free_state(GlueCore *g, const char *fn, void **state);
int glue_serialized_size(GlueCore *g, const char *fn, const GlueSaved *s, const char *token, size_t *size);
int glue_serialize(GlueCore *g, const char *fn, const GlueSaved *s, const char *token, unsigned char *buffer,
                   size_t size);
/* fn: the serialised state b into reuse (a live state of g) or, if NULL, a new state; *out: the state. */
int glue_deserialize(GlueCore *g, const char *fn, const unsigned char *b, size_t size, const char *token,
                     GlueSaved *reuse, GlueSaved **out);

#endif
