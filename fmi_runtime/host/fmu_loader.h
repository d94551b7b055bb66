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
#include "fmi3FunctionTypes.h"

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

/* The FMI 3.0 Co-Simulation functions the C host calls, from one loaded binary. */
typedef struct {
    void *lib;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *freeInstance;
    fmi3EnterInitializationModeTYPE *enterInit;
    fmi3ExitInitializationModeTYPE *exitInit;
    fmi3TerminateTYPE *terminate;
    fmi3DoStepTYPE *doStep;
    fmi3GetFloat64TYPE *getFloat64;
    fmi3SetFloat64TYPE *setFloat64;
    fmi3SetInt32TYPE *setInt32;
    fmi3SetBooleanTYPE *setBoolean;
} Fmu3Functions;

/* Whether the binary `so` is an FMI 3.0 one (exports fmi3InstantiateCoSimulation); 0 also if
 * it cannot be loaded. */
int fmu_is_fmi3(const char *so);

/* As fmu_load, for the FMI 3.0 functions of Fmu3Functions. */
int fmu_load3(Fmu3Functions *f, const char *so, char *err, size_t errlen);

/* As fmu_unload. */
void fmu_unload3(Fmu3Functions *f);

#endif /* FMU_LOADER_H */
