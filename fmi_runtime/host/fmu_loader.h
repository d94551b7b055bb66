/*
 * fmu_loader.h -- load the FMI 2.0 Co-Simulation functions of an FMU binary (dlopen + dlsym;
 * on Windows LoadLibraryA + GetProcAddress).
 *
 * Shared by the two C masters of the project: the C host (fmi_runtime/host/fmu_host.c) and
 * the native batch master (cosim/engine/native/batch_master.c); both compile fmu_loader.c.
 */
#ifndef FMU_LOADER_H
#define FMU_LOADER_H

#include <stddef.h>

#include "fmi2Functions.h"

/* The FMI functions a co-simulation master calls, from one loaded binary. */
typedef struct {
    void *lib; /* the dlopen (Windows: LoadLibraryA) handle */
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInit;
    fmi2ExitInitializationModeTYPE *exitInit;
    fmi2TerminateTYPE *terminate;
    fmi2DoStepTYPE *doStep;
    fmi2GetRealTYPE *getReal;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
} FmuFunctions;

/*
 * Load the binary `so` (RTLD_NOW | RTLD_LOCAL) and look up every function of FmuFunctions.
 * Returns 0 on success; else -1 with the library closed, *f zeroed and a message in err
 * (errlen bytes): "cannot load SO: <dlerror>" (Windows: "LoadLibrary error <code>") or
 * "missing symbol NAME in SO" (the first missing one).
 */
int fmu_load(FmuFunctions *f, const char *so, char *err, size_t errlen);

/* Close the library of a loaded binary (no-op if none); *f is zeroed. */
void fmu_unload(FmuFunctions *f);

#endif /* FMU_LOADER_H */
