/*
 * fmi2_host.c: a minimal FMI 2.0 co-simulation host for the tests and the benchmark of the C FMUs, built for
 * Linux (dlopen) and, with mingw-w64, for Windows (LoadLibrary; run under Wine).
 *
 *   fmi2_host LIBRARY GUID RESOURCE_URI STEPS H MODE [r:VR=VALUE | i:VR=VALUE | b:VR=0|1 | s:VR=TEXT |
 *                                                     in:VR,VR,VR | u:VR=A,B | out:VR,...]...
 *
 * Sets the parameters (r:, i:, b:, s:) in instantiated mode, then steps STEPS times by H from 0. Before each
 * step the inputs in: get tau_k = 40 k - 400 + 9 (n % 97), and an input u:VR=A,B gets A + B (n % 97)
 * (arithmetic only: the same doubles on every platform).
 * MODE "values": after every step, prints the bits of every out: value in hexadecimal, one line per step.
 * MODE "bench": prints the nanoseconds per doStep (with the inputs set and the outputs read each step).
 * Exits 1 with a message on any status other than fmi2OK.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdarg.h>
#include <stdint.h>
#include <time.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
#define LOAD(p) ((void *)LoadLibraryA(p))
#define SYM(h, n) ((void *)GetProcAddress((HMODULE)(h), n))
#else
#include <dlfcn.h>
#define LOAD(p) dlopen(p, RTLD_NOW | RTLD_LOCAL)
#define SYM(h, n) dlsym(h, n)
#endif

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", name, (int)status, category);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fprintf(stderr, "\n");
}

static double now(void)
{
#ifdef _WIN32
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
#endif
}

#define CHECK(call) do { fmi2Status st_ = (call); if (st_ != fmi2OK) { \
    fprintf(stderr, "%s returned %d\n", #call, (int)st_); return 1; } } while (0)

static int parse_vrs(const char *text, fmi2ValueReference *vrs, int max)
{
    int n = 0;
    while (*text && n < max) {
        vrs[n++] = (fmi2ValueReference)strtoul(text, (char **)&text, 10);
        if (*text == ',')
            ++text;
    }
    return n;
}

int main(int argc, char **argv)
{
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference in[16], out[64], uvr[32];
    fmi2Real u[16], y[64], ua[32], ub[32], uv[32];
    int n_in = 0, n_out = 0, n_u = 0, steps, bench;
    double h, t = 0.0, t0;
    void *lib;
    fmi2Component c;
    if (argc < 7) {
        fprintf(stderr, "usage: fmi2_host LIBRARY GUID RESOURCE_URI STEPS H values|bench [args...]\n");
        return 2;
    }
    steps = atoi(argv[4]);
    h = strtod(argv[5], NULL);
    bench = strcmp(argv[6], "bench") == 0;
    lib = LOAD(argv[1]);
    if (lib == NULL) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 1;
    }
#define F(name) name##TYPE *name = (name##TYPE *)SYM(lib, #name)
    F(fmi2Instantiate); F(fmi2SetupExperiment); F(fmi2EnterInitializationMode); F(fmi2ExitInitializationMode);
    F(fmi2SetReal); F(fmi2SetInteger); F(fmi2SetBoolean); F(fmi2SetString); F(fmi2GetReal); F(fmi2DoStep); F(fmi2Terminate);
    F(fmi2FreeInstance);
    if (!fmi2Instantiate || !fmi2DoStep || !fmi2FreeInstance) {
        fprintf(stderr, "%s does not export the fmi2 functions\n", argv[1]);
        return 1;
    }
    c = fmi2Instantiate("host", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False);
    if (c == NULL) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 1;
    }
    for (int a = 7; a < argc; ++a) {
        char *arg = argv[a], *eq = strchr(arg, '=');
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(strchr(arg, ':') + 1, NULL, 10);
        if (strncmp(arg, "in:", 3) == 0) {
            n_in = parse_vrs(arg + 3, in, 16);
        } else if (strncmp(arg, "out:", 4) == 0) {
            n_out = parse_vrs(arg + 4, out, 64);
        } else if (strncmp(arg, "u:", 2) == 0 && n_u < 32) {
            char *comma = strchr(eq + 1, ',');
            uvr[n_u] = vr;
            ua[n_u] = strtod(eq + 1, NULL);
            ub[n_u] = comma ? strtod(comma + 1, NULL) : 0.0;
            ++n_u;
        } else if (strncmp(arg, "b:", 2) == 0) {
            fmi2Boolean v = atoi(eq + 1) ? fmi2True : fmi2False;
            CHECK(fmi2SetBoolean(c, &vr, 1, &v));
        } else if (strncmp(arg, "r:", 2) == 0) {
            fmi2Real v = strtod(eq + 1, NULL);
            CHECK(fmi2SetReal(c, &vr, 1, &v));
        } else if (strncmp(arg, "i:", 2) == 0) {
            fmi2Integer v = atoi(eq + 1);
            CHECK(fmi2SetInteger(c, &vr, 1, &v));
        } else if (strncmp(arg, "s:", 2) == 0) {
            fmi2String v = eq + 1;
            CHECK(fmi2SetString(c, &vr, 1, &v));
        }
    }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    t0 = now();
    for (int n = 0; n < steps; ++n) {
        for (int k = 0; k < n_in; ++k)
            u[k] = 40.0 * (k + 1) - 400.0 + 9.0 * (n % 97);
        if (n_in)
            CHECK(fmi2SetReal(c, in, (size_t)n_in, u));
        for (int k = 0; k < n_u; ++k)
            uv[k] = ua[k] + ub[k] * (n % 97);
        if (n_u)
            CHECK(fmi2SetReal(c, uvr, (size_t)n_u, uv));
        CHECK(fmi2DoStep(c, t, h, fmi2True));
        t = (n + 1) * h;
        if (n_out)
            CHECK(fmi2GetReal(c, out, (size_t)n_out, y));
        if (!bench) {
            for (int k = 0; k < n_out; ++k) {
                uint64_t bits;
                memcpy(&bits, &y[k], 8);
                printf("%s%016llx", k ? " " : "", (unsigned long long)bits);
            }
            printf("\n");
        }
    }
    if (bench)
        printf("%.1f\n", 1e9 * (now() - t0) / steps);
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}
