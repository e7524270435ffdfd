/* The project's own C importer for bench/fmu_step.py: loads the FMI 3 binary with dlopen and
 * runs the same loop as the Python bench (set 2 inputs, doStep 1 ms, get 11 outputs), timing it.
 * usage: fmu_step_harness BINARY.so UNZIPDIR TOKEN TICKS */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi3Functions.h"

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing %s\n", #name); return 1; }

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv) {
    void *lib;
    fmi3Instance inst;
    const fmi3ValueReference in_vr[2] = {12, 13}, out_vr[11] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
    fmi3Float64 in[2], out[11], last;
    fmi3Boolean ev, term, early;
    long k, ticks;
    double t0, t1;
    if (argc != 5) { fprintf(stderr, "usage: %s BINARY UNZIPDIR TOKEN TICKS\n", argv[0]); return 2; }
    ticks = atol(argv[4]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3EnterInitializationMode) LOAD(fmi3ExitInitializationMode)
    LOAD(fmi3SetFloat64) LOAD(fmi3GetFloat64) LOAD(fmi3DoStep) LOAD(fmi3FreeInstance)
    inst = fmi3InstantiateCoSimulation("bench", argv[3], argv[2], fmi3False, fmi3False, fmi3False, fmi3False,
                                       NULL, 0, NULL, NULL, NULL);
    if (!inst) { fprintf(stderr, "instantiation failed\n"); return 1; }
    fmi3EnterInitializationMode(inst, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    fmi3ExitInitializationMode(inst);
    t0 = now();
    for (k = 0; k < ticks; k++) {
        in[0] = 0.4;
        in[1] = 0.25 * sin(0.7 * k * 1e-3);
        if (fmi3SetFloat64(inst, in_vr, 2, in, 2) > fmi3Warning) return 1;
        /* the step as PlantFMU.advance_to gives it, the difference of two tick times: x equal to the last bit */
        if (fmi3DoStep(inst, k * 1e-3, (k + 1) * 1e-3 - k * 1e-3, fmi3True, &ev, &term, &early, &last) > fmi3Warning) return 1;
        if (fmi3GetFloat64(inst, out_vr, 11, out, 11) > fmi3Warning) return 1;
    }
    t1 = now();
    printf("%.6f %.17g\n", (t1 - t0) / ticks * 1e6, out[0]);
    fmi3FreeInstance(inst);
    return 0;
}
