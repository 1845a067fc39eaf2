/*
 * fmi3_host.c: a minimal FMI 3.0 co-simulation host for the tests of the FMI 3.0 C FMUs, built for Linux
 * (dlopen) and, with mingw-w64, for Windows (LoadLibrary; run under Wine).
 *
 *   fmi3_host LIBRARY TOKEN RESOURCE_PATH STEPS H [r:VR=V,V.. | i:VR=V,V.. | b:VR=0|1,.. | in:VR*N |
 *                                                  u:VR=A,B,A,B.. | out:VR*N,VR*N,..]...
 *
 * Sets the parameters (r: Float64, i: Int32, b: Boolean; a scalar or a whole array) in instantiated mode, then
 * steps STEPS times by H from 0. Before each step the array input in:VR*N gets tau_k = 40 (k + 1) - 400 + 9 (n % 97)
 * for k = 0 .. N-1, and an input u:VR=A,B,.. gets A_k + B_k (n % 97) per element (arithmetic only: the same doubles
 * on every platform). After every step, prints the bits of every out: value in hexadecimal, one line per step.
 * Exits 1 with a message on any status other than fmi3OK.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdint.h>

#include "fmi3Functions.h"

#ifdef _WIN32
#include <windows.h>
#define LOAD(p) ((void *)LoadLibraryA(p))
#define SYM(h, n) ((void *)GetProcAddress((HMODULE)(h), n))
#else
#include <dlfcn.h>
#define LOAD(p) dlopen(p, RTLD_NOW | RTLD_LOCAL)
#define SYM(h, n) dlsym(h, n)
#endif

#define MAXV 64

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", (int)status, category ? category : "(null)", message);
}

#define CHECK(call) do { fmi3Status st_ = (call); if (st_ != fmi3OK) { \
    fprintf(stderr, "%s returned %d\n", #call, (int)st_); return 1; } } while (0)

/* "V,V,.." into doubles; the count */
static int parse_reals(const char *text, double *v, int max)
{
    int n = 0;
    while (*text && n < max) {
        v[n++] = strtod(text, (char **)&text);
        if (*text == ',')
            ++text;
    }
    return n;
}

/* "VR*N,VR*N,.." into value references and sizes; the count */
static int parse_arrays(const char *text, fmi3ValueReference *vrs, int *sizes, int max)
{
    int n = 0;
    while (*text && n < max) {
        vrs[n] = (fmi3ValueReference)strtoul(text, (char **)&text, 10);
        sizes[n] = 1;
        if (*text == '*')
            sizes[n] = (int)strtol(text + 1, (char **)&text, 10);
        ++n;
        if (*text == ',')
            ++text;
    }
    return n;
}

int main(int argc, char **argv)
{
    fmi3ValueReference in_vr = 0, out_vr[MAXV], u_vr[MAXV];
    int n_in = 0, n_out = 0, out_size[MAXV], n_u = 0, u_size[MAXV], out_total = 0, steps;
    double u_ab[MAXV][2 * MAXV], y[MAXV * 4], x[MAXV], h, t = 0.0;
    void *lib;
    fmi3Instance c;
    if (argc < 6) {
        fprintf(stderr, "usage: fmi3_host LIBRARY TOKEN RESOURCE_PATH STEPS H [args...]\n");
        return 2;
    }
    steps = atoi(argv[4]);
    h = strtod(argv[5], NULL);
    lib = LOAD(argv[1]);
    if (lib == NULL) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 1;
    }
#define F(name) name##TYPE *name = (name##TYPE *)SYM(lib, #name)
    F(fmi3InstantiateCoSimulation); F(fmi3EnterInitializationMode); F(fmi3ExitInitializationMode);
    F(fmi3SetFloat64); F(fmi3SetInt32); F(fmi3SetBoolean); F(fmi3GetFloat64); F(fmi3DoStep); F(fmi3Terminate);
    F(fmi3FreeInstance);
    if (!fmi3InstantiateCoSimulation || !fmi3DoStep || !fmi3FreeInstance || !fmi3SetFloat64 || !fmi3GetFloat64) {
        fprintf(stderr, "%s does not export the fmi3 functions\n", argv[1]);
        return 1;
    }
    c = fmi3InstantiateCoSimulation("host", argv[2], argv[3], fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                    NULL, logger, NULL);
    if (c == NULL) {
        fprintf(stderr, "fmi3InstantiateCoSimulation failed\n");
        return 1;
    }
    for (int a = 6; a < argc; ++a) {
        char *arg = argv[a], *eq = strchr(arg, '=');
        fmi3ValueReference vr = (fmi3ValueReference)strtoul(strchr(arg, ':') + 1, NULL, 10);
        double v[MAXV];
        int n = eq ? parse_reals(eq + 1, v, MAXV) : 0;
        if (strncmp(arg, "in:", 3) == 0) {
            int size = 0;
            parse_arrays(arg + 3, &in_vr, &size, 1);
            n_in = size;
        } else if (strncmp(arg, "out:", 4) == 0) {
            n_out = parse_arrays(arg + 4, out_vr, out_size, MAXV);
            for (int k = 0; k < n_out; ++k)
                out_total += out_size[k];
        } else if (strncmp(arg, "u:", 2) == 0 && n_u < MAXV) {
            u_vr[n_u] = vr;
            u_size[n_u] = n / 2;
            memcpy(u_ab[n_u], v, sizeof(double) * (size_t)n);
            ++n_u;
        } else if (strncmp(arg, "b:", 2) == 0) {
            fmi3Boolean b[MAXV];
            for (int k = 0; k < n; ++k)
                b[k] = v[k] != 0.0;
            CHECK(fmi3SetBoolean(c, &vr, 1, b, (size_t)n));
        } else if (strncmp(arg, "r:", 2) == 0) {
            CHECK(fmi3SetFloat64(c, &vr, 1, v, (size_t)n));
        } else if (strncmp(arg, "i:", 2) == 0) {
            fmi3Int32 iv[MAXV];
            for (int k = 0; k < n; ++k)
                iv[k] = (fmi3Int32)v[k];
            CHECK(fmi3SetInt32(c, &vr, 1, iv, (size_t)n));
        }
    }
    CHECK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    CHECK(fmi3ExitInitializationMode(c));
    for (int n = 0; n < steps; ++n) {
        fmi3Boolean event, terminate, early;
        fmi3Float64 last;
        for (int k = 0; k < n_in; ++k)
            x[k] = 40.0 * (k + 1) - 400.0 + 9.0 * (n % 97);
        if (n_in)
            CHECK(fmi3SetFloat64(c, &in_vr, 1, x, (size_t)n_in));
        for (int j = 0; j < n_u; ++j) {
            for (int k = 0; k < u_size[j]; ++k)
                x[k] = u_ab[j][2 * k] + u_ab[j][2 * k + 1] * (n % 97);
            CHECK(fmi3SetFloat64(c, &u_vr[j], 1, x, (size_t)u_size[j]));
        }
        CHECK(fmi3DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last));
        t = (n + 1) * h;
        if (n_out)
            CHECK(fmi3GetFloat64(c, out_vr, (size_t)n_out, y, (size_t)out_total));
        for (int k = 0; k < out_total; ++k) {
            uint64_t bits;
            memcpy(&bits, &y[k], 8);
            printf("%s%016llx", k ? " " : "", (unsigned long long)bits);
        }
        printf("\n");
    }
    CHECK(fmi3Terminate(c));
    fmi3FreeInstance(c);
    return 0;
}
