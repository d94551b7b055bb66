/* fmu_loader.c -- see fmu_loader.h. */
#include <dlfcn.h>
#include <stdio.h>
#include <string.h>

#include "fmu_loader.h"

/* dlsym(lib, name); on the first missing symbol (*ok still 1) the message, and *ok = 0. */
static void *symbol(void *lib, const char *name, const char *so, char *err, size_t errlen,
                    int *ok)
{
    void *p = dlsym(lib, name);
    if (!p && *ok) {
        snprintf(err, errlen, "missing symbol %s in %s", name, so);
        *ok = 0;
    }
    return p;
}

int fmu_load(FmuFunctions *f, const char *so, char *err, size_t errlen)
{
    int ok = 1;
    memset(f, 0, sizeof *f);
    f->lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) {
        snprintf(err, errlen, "cannot load %s: %s", so, dlerror());
        return -1;
    }
#define SYM(field, type, name) f->field = (type *)symbol(f->lib, name, so, err, errlen, &ok)
    SYM(instantiate, fmi2InstantiateTYPE, "fmi2Instantiate");
    SYM(freeInstance, fmi2FreeInstanceTYPE, "fmi2FreeInstance");
    SYM(setupExperiment, fmi2SetupExperimentTYPE, "fmi2SetupExperiment");
    SYM(enterInit, fmi2EnterInitializationModeTYPE, "fmi2EnterInitializationMode");
    SYM(exitInit, fmi2ExitInitializationModeTYPE, "fmi2ExitInitializationMode");
    SYM(terminate, fmi2TerminateTYPE, "fmi2Terminate");
    SYM(doStep, fmi2DoStepTYPE, "fmi2DoStep");
    SYM(getReal, fmi2GetRealTYPE, "fmi2GetReal");
    SYM(setReal, fmi2SetRealTYPE, "fmi2SetReal");
    SYM(setInteger, fmi2SetIntegerTYPE, "fmi2SetInteger");
    SYM(setBoolean, fmi2SetBooleanTYPE, "fmi2SetBoolean");
#undef SYM
    if (!ok) {
        fmu_unload(f);
        return -1;
    }
    return 0;
}

void fmu_unload(FmuFunctions *f)
{
    if (f->lib) dlclose(f->lib);
    memset(f, 0, sizeof *f);
}
