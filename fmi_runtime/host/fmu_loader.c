/* fmu_loader.c -- see fmu_loader.h. */
#include <stdio.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#endif

#include "fmu_loader.h"

/* The platform's shared-library calls: dlopen / dlsym / dlclose, or on Windows LoadLibraryA /
 * GetProcAddress / FreeLibrary (the same FmuFunctions for the C host built for win64). */
#ifdef _WIN32
static void *open_library(const char *so) { return (void *)LoadLibraryA(so); }

static void *find_symbol(void *lib, const char *name)
{
    FARPROC p = GetProcAddress((HMODULE)lib, name);
    void *q;
    memcpy(&q, &p, sizeof q); /* a function pointer as the void * FmuFunctions stores */
    return q;
}

static void close_library(void *lib) { FreeLibrary((HMODULE)lib); }

static const char *load_error(void)
{
    static char text[64];
    snprintf(text, sizeof text, "LoadLibrary error %lu", (unsigned long)GetLastError());
    return text;
}
#else
static void *open_library(const char *so) { return dlopen(so, RTLD_NOW | RTLD_LOCAL); }
static void *find_symbol(void *lib, const char *name) { return dlsym(lib, name); }
static void close_library(void *lib) { dlclose(lib); }
static const char *load_error(void) { return dlerror(); }
#endif

/* The symbol `name`; on the first missing symbol (*ok still 1) the message, and *ok = 0. */
static void *symbol(void *lib, const char *name, const char *so, char *err, size_t errlen,
                    int *ok)
{
    void *p = find_symbol(lib, name);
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
    f->lib = open_library(so);
    if (!f->lib) {
        snprintf(err, errlen, "cannot load %s: %s", so, load_error());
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
    if (f->lib) close_library(f->lib);
    memset(f, 0, sizeof *f);
}

int fmu_is_fmi3(const char *so)
{
    void *lib = open_library(so);
    int fmi3 = lib && find_symbol(lib, "fmi3InstantiateCoSimulation") != NULL;
    if (lib) close_library(lib);
    return fmi3;
}

int fmu_load3(Fmu3Functions *f, const char *so, char *err, size_t errlen)
{
    int ok = 1;
    memset(f, 0, sizeof *f);
    f->lib = open_library(so);
    if (!f->lib) {
        snprintf(err, errlen, "cannot load %s: %s", so, load_error());
        return -1;
    }
#define SYM(field, type, name) f->field = (type *)symbol(f->lib, name, so, err, errlen, &ok)
    SYM(instantiate, fmi3InstantiateCoSimulationTYPE, "fmi3InstantiateCoSimulation");
    SYM(freeInstance, fmi3FreeInstanceTYPE, "fmi3FreeInstance");
    SYM(enterInit, fmi3EnterInitializationModeTYPE, "fmi3EnterInitializationMode");
    SYM(exitInit, fmi3ExitInitializationModeTYPE, "fmi3ExitInitializationMode");
    SYM(terminate, fmi3TerminateTYPE, "fmi3Terminate");
    SYM(doStep, fmi3DoStepTYPE, "fmi3DoStep");
    SYM(getFloat64, fmi3GetFloat64TYPE, "fmi3GetFloat64");
    SYM(setFloat64, fmi3SetFloat64TYPE, "fmi3SetFloat64");
    SYM(setInt32, fmi3SetInt32TYPE, "fmi3SetInt32");
    SYM(setBoolean, fmi3SetBooleanTYPE, "fmi3SetBoolean");
#undef SYM
    if (!ok) {
        fmu_unload3(f);
        return -1;
    }
    return 0;
}

void fmu_unload3(Fmu3Functions *f)
{
    if (f->lib) close_library(f->lib);
    memset(f, 0, sizeof *f);
}
