/* The co-simulation master's stepping loop over an exchange plan (cosim/native_exchange.py).
 *
 * The plan is made in Python (cosim.master.make_plan): for every unit its FMI 2.0
 * functions and component, and the exchange as a list of operations on one flat
 * buffer of doubles. This loop only executes it, step after step, exactly as the
 * Python loop of cosim.master does: fmi2DoStep(t_n, h) on every unit in order, the
 * operations in order, then the recorded values of t_{n+1} copied into a row.
 * Time is t_n = t0 + n h (n counted, never summed). The first status above
 * fmi2Warning stops the loop: the steps completed so far are returned, with which
 * call failed and how, and nothing is called after it.
 *
 * No FMU is called with anything the Python loop would not pass: the same value
 * references, counts, pointers into the same buffer. Compiled with
 * -ffp-contract=off: t0 + n h must not become a fused multiply-add (one rounding
 * instead of Python's two), or the times would differ from the Python loop's.
 */
#include <stddef.h>

typedef unsigned int fmi2ValueReference;
typedef int (*get_real_fn)(void *, const fmi2ValueReference *, size_t, double *);
typedef int (*set_real_fn)(void *, const fmi2ValueReference *, size_t, const double *);
typedef int (*do_step_fn)(void *, double, double, int);

enum { OP_GET = 0, OP_SET = 1, OP_SET_GATHERED = 2 };
enum { FMI2_WARNING = 1 };
enum { NO_FAILURE = -1, DO_STEP_FAILED = -2 };

typedef struct {
    int kind;                       /* OP_GET, OP_SET or OP_SET_GATHERED */
    int unit;                       /* index into the plan's units */
    const fmi2ValueReference *refs;
    size_t n;
    size_t offset;                  /* OP_GET: first destination in values; OP_SET: first source */
    const size_t *sources;          /* OP_SET_GATHERED: n indices into values */
    double *scratch;                /* OP_SET_GATHERED: n doubles */
} exchange_op;

typedef struct {
    int n_units;
    void *const *components;
    const get_real_fn *get_real;
    const set_real_fn *set_real;
    const do_step_fn *do_step;
    int n_ops;
    const exchange_op *ops;
    double *values;
    int n_recorded;
    const size_t *recorded;         /* indices into values, in the order of the recorded names */
} exchange_plan;

/* Run steps n0 .. n0 + count - 1. Row k of rows (1 + n_recorded doubles) receives
 * t_{n0+k+1} and the recorded values after step n0 + k; *done counts the steps
 * completed so far (kept current, so that a caller interrupted while the loop runs
 * knows which rows are complete). Returns *failed: NO_FAILURE, DO_STEP_FAILED
 * (statuses[u] holds every unit's doStep status of the failed step) or the index
 * of the failed operation (statuses[0] holds its status). */
int exchange_run(const exchange_plan *p, double t0, double h, long n0, long count, double *rows,
                 int *statuses, long *done)
{
    const size_t width = (size_t)p->n_recorded + 1;
    double *values = p->values;
    *done = 0;
    for (long k = 0; k < count; k++) {
        const long n = n0 + k;
        const double t = n == 0 ? t0 : t0 + (double)n * h;
        int step_failed = 0;
        for (int u = 0; u < p->n_units; u++) {
            statuses[u] = p->do_step[u](p->components[u], t, h, 1);
            if (statuses[u] > FMI2_WARNING)
                step_failed = 1;
        }
        if (step_failed)
            return DO_STEP_FAILED;
        for (int j = 0; j < p->n_ops; j++) {
            const exchange_op *op = &p->ops[j];
            void *c = p->components[op->unit];
            int status;
            if (op->kind == OP_GET) {
                status = p->get_real[op->unit](c, op->refs, op->n, values + op->offset);
            } else if (op->kind == OP_SET) {
                status = p->set_real[op->unit](c, op->refs, op->n, values + op->offset);
            } else {
                for (size_t i = 0; i < op->n; i++)
                    op->scratch[i] = values[op->sources[i]];
                status = p->set_real[op->unit](c, op->refs, op->n, op->scratch);
            }
            if (status > FMI2_WARNING) {
                statuses[0] = status;
                return j;
            }
        }
        double *row = rows + (size_t)k * width;
        row[0] = t0 + (double)(n + 1) * h;
        for (int i = 0; i < p->n_recorded; i++)
            row[i + 1] = values[p->recorded[i]];
        *done = k + 1;
    }
    return NO_FAILURE;
}
