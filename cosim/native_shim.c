/*
 * Loader shim of a pythonfmu FMU: what a non-Python host needs, inside the FMU.
 *
 * cosim/build.py compiles this file into binaries/linux64/<model>.so, the library
 * the host loads, and renames pythonfmu's own library to <model>_pythonfmu.so.
 * The shim's dynamic section lists, in this order,
 *
 *     NEEDED  <model>_pythonfmu.so   (found through RUNPATH $ORIGIN)
 *     NEEDED  libpython3.X.so.1.0    (RUNPATH: the build interpreter's LIBDIR)
 *     FLAGS_1 NODELETE
 *
 * It exports no symbol: the host's dlsym(handle, "fmi2Instantiate") searches the
 * shim and then its dependencies, and finds pythonfmu's functions. The dynamic
 * loader relocates pythonfmu's library against libpython (part of the same
 * load), then runs the constructors of the dependencies before this one, so
 * when shim_load() runs, pythonfmu's static initialisers have already
 * registered their destructors with the C runtime. shim_load() then
 *
 * 1. makes libpython global (dlopen RTLD_NOLOAD | RTLD_GLOBAL): the extension
 *    modules the embedded interpreter loads later (numpy's, ctypes') resolve
 *    their Python symbols in the global scope only;
 * 2. registers pythonfmu's exported finalizePythonInterpreter() with atexit().
 *    exit() runs its handlers in the reverse order of registration, so this
 *    one runs before the destructor of pythonfmu's static
 *    std::shared_ptr<PyState>, and releases the interpreter while that
 *    pointer is alive. Without it the destructor releases the PyState first and
 *    pythonfmu's __attribute__((destructor)) then assigns to the destroyed
 *    pointer and releases it a second time ("free(): corrupted unsorted
 *    chunks", exit 134). With it the later destructor and assignment see an
 *    empty pointer and do nothing.
 *
 * NODELETE keeps the shim and its dependencies mapped after dlclose(), so the
 * registered function stays valid until exit.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#ifndef SHIM_LIBPYTHON
#error "compile with -DSHIM_LIBPYTHON=\"libpython3.X.so.1.0\""
#endif

__attribute__((constructor)) static void shim_load(void)
{
    if (dlopen(SHIM_LIBPYTHON, RTLD_NOW | RTLD_NOLOAD | RTLD_GLOBAL) == NULL) {
        fprintf(stderr, "pythonfmu shim: cannot make %s global: %s\n", SHIM_LIBPYTHON, dlerror());
    }
    /* the next definition after this object in its own search order: its first dependency */
    void (*finalize)(void) = (void (*)(void))dlsym(RTLD_NEXT, "finalizePythonInterpreter");
    if (finalize == NULL) {
        fprintf(stderr, "pythonfmu shim: no finalizePythonInterpreter: %s\n", dlerror());
    } else if (atexit(finalize) != 0) {
        fprintf(stderr, "pythonfmu shim: atexit refused finalizePythonInterpreter\n");
    }
}
