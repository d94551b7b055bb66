/*
 * fmi3Functions.c -- the FMI 3.0 API layer (Co-Simulation, Model Exchange) of the shared
 * runtime.
 *
 * Like the Modelica Reference-FMUs (one model, one thin API layer per FMI version), this
 * layer holds no state machine and no model logic: every call is forwarded to the FMI 2
 * core (fmi2Functions.c, compiled with FMI_VERSION 3 so that its fmi2 functions are not
 * exported), which does the state checks, the argument and permission checks, the
 * range checks and the logging. This layer only translates:
 *   - value references: FMI 3.0 (section 2.4.7.1) numbers all variables uniquely; here
 *     0 is the independent variable time, then the Reals, Integers and Booleans in the
 *     order of their FMI 2 value references (ModelSpec.fmi3_value_references);
 *   - types: Float64 = fmi2Real, Int32 = fmi2Integer, Boolean (C bool) <-> fmi2Boolean;
 *   - the logger (fmi3LogMessageCallback) and the instantiation (instantiationToken =
 *     the core's GUID);
 *   - fmi3EnterInitializationMode = fmi2SetupExperiment + fmi2EnterInitializationMode,
 *     fmi3DoStep = fmi2DoStep (never early return, no event handling);
 *   - Model Exchange (a model with HAS_MODEL_EXCHANGE): fmi3EnterEventMode,
 *     fmi3UpdateDiscreteStates (= fmi2NewDiscreteStates), fmi3EnterContinuousTimeMode,
 *     fmi3CompletedIntegratorStep, fmi3SetTime, fmi3Get/SetContinuousStates,
 *     fmi3GetContinuousStateDerivatives (= fmi2GetDerivatives), fmi3GetEventIndicators,
 *     fmi3GetNominalsOfContinuousStates onto their FMI 2 functions; the numbers of states
 *     (NX) and event indicators (none).
 *   - a clocked model (HAS_CLOCK: one input clock VR3_CLOCK of fixed interval, the
 *     parameter CLOCK_INTERVAL_VR): Co-Simulation with event mode only; after
 *     fmi3ExitInitializationMode and fmi3EnterEventMode the importer sets the clocked
 *     inputs and the clock (fmi3SetClock: comp->d.clockTicked, the model samples),
 *     fmi3UpdateDiscreteStates, reads the outputs, fmi3EnterStepMode, fmi3DoStep (which
 *     commits the sample); fmi3GetIntervalDecimal gives the interval, the shift is 0.
 * Offered: Co-Simulation without event mode (hasEventMode="false") or, clocked, with it;
 * Model Exchange if the model has it, FMU state get/set and serialization. Every other
 * function returns fmi3Error and logs why.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "fmi3Functions.h"

/* The FMI 2 core (fmi2Functions.c): hidden functions, declared here by their types. */
fmi2InstantiateTYPE fmi2Instantiate;
fmi2FreeInstanceTYPE fmi2FreeInstance;
fmi2SetDebugLoggingTYPE fmi2SetDebugLogging;
fmi2SetupExperimentTYPE fmi2SetupExperiment;
fmi2EnterInitializationModeTYPE fmi2EnterInitializationMode;
fmi2ExitInitializationModeTYPE fmi2ExitInitializationMode;
fmi2TerminateTYPE fmi2Terminate;
fmi2ResetTYPE fmi2Reset;
fmi2GetRealTYPE fmi2GetReal;
fmi2GetIntegerTYPE fmi2GetInteger;
fmi2GetBooleanTYPE fmi2GetBoolean;
fmi2SetRealTYPE fmi2SetReal;
fmi2SetIntegerTYPE fmi2SetInteger;
fmi2SetBooleanTYPE fmi2SetBoolean;
fmi2DoStepTYPE fmi2DoStep;
fmi2GetFMUstateTYPE fmi2GetFMUstate;
fmi2SetFMUstateTYPE fmi2SetFMUstate;
fmi2FreeFMUstateTYPE fmi2FreeFMUstate;
fmi2SerializedFMUstateSizeTYPE fmi2SerializedFMUstateSize;
fmi2SerializeFMUstateTYPE fmi2SerializeFMUstate;
fmi2DeSerializeFMUstateTYPE fmi2DeSerializeFMUstate;
#if HAS_MODEL_EXCHANGE
fmi2EnterEventModeTYPE fmi2EnterEventMode;
fmi2NewDiscreteStatesTYPE fmi2NewDiscreteStates;
fmi2EnterContinuousTimeModeTYPE fmi2EnterContinuousTimeMode;
fmi2CompletedIntegratorStepTYPE fmi2CompletedIntegratorStep;
fmi2SetTimeTYPE fmi2SetTime;
fmi2SetContinuousStatesTYPE fmi2SetContinuousStates;
fmi2GetDerivativesTYPE fmi2GetDerivatives;
fmi2GetEventIndicatorsTYPE fmi2GetEventIndicators;
fmi2GetContinuousStatesTYPE fmi2GetContinuousStates;
fmi2GetNominalsOfContinuousStatesTYPE fmi2GetNominalsOfContinuousStates;
#endif

typedef struct {
    fmi2Component core;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logMessage;
    int modelExchange; /* instantiated by fmi3InstantiateModelExchange */
    int eventMode;     /* HAS_CLOCK: in Event Mode (else Step Mode once initialized) */
    int intervalRead;  /* HAS_CLOCK: fmi3GetIntervalDecimal was called since initialization */
} Instance3;

/* fmi2 statuses and fmi3 statuses have the same values (OK .. Fatal). */
#define S3(status) ((fmi3Status)(status))

static void bridgeLogger(fmi2ComponentEnvironment env, fmi2String instanceName,
                         fmi2Status status, fmi2String category, fmi2String message, ...) {
    const Instance3 *inst = (const Instance3 *)env;
    char text[2048];
    va_list args;
    (void)instanceName;
    if (!inst || !inst->logMessage) return;
    va_start(args, message); /* the core escapes '%': formatting restores the text */
    vsnprintf(text, sizeof(text), message ? message : "", args);
    va_end(args);
    inst->logMessage(inst->environment, S3(status), category, text);
}

#define CORE(instance) (((Instance3 *)(instance))->core)
#define COMP(instance) ((ModelInstance *)CORE(instance))
#define CHECK(instance)                                                                     \
    if (!(instance)) return fmi3Error

/* Log through the core's logger and refuse. */
static fmi3Status refuse(fmi3Instance instance, const char *function, const char *why) {
    if (instance) logError(COMP(instance), "%s: %s", function, why);
    return fmi3Error;
}

/* ---- value references ---- */

typedef enum { KIND_FLOAT64, KIND_INT32, KIND_BOOLEAN } Kind;
static const char *const KIND_NAMES[] = {"Float64", "Int32", "Boolean"};
static const size_t KIND_BASE[] = {1, 1 + N_REALS, 1 + N_REALS + N_INTEGERS};
static const size_t KIND_COUNT[] = {N_REALS, N_INTEGERS, N_BOOLEANS};

/* The FMI 2 value reference of an FMI 3 one of a variable of this kind, or -1 (logged). */
static long coreReference(fmi3Instance instance, const char *function, Kind kind,
                          fmi3ValueReference vr) {
    if (vr >= KIND_BASE[kind] && vr < KIND_BASE[kind] + KIND_COUNT[kind])
        return (long)(vr - KIND_BASE[kind]);
    if (vr == 0 && kind == KIND_FLOAT64) return -2; /* time */
    logError(COMP(instance), "%s: %u is not a valid value reference of a %s variable.", function,
             (unsigned)vr, KIND_NAMES[kind]);
    return -1;
}

static int badArrays(fmi3Instance instance, const char *function, const void *vr, size_t nvr,
                     const void *values, size_t nValues) {
    if (nValues != nvr) {
        logError(COMP(instance), "%s: nValues = %lu must equal nValueReferences = %lu (the model "
                 "has no array variables).", function, (unsigned long)nValues, (unsigned long)nvr);
        return 1;
    }
    if (nvr > 0 && (!vr || !values)) {
        logError(COMP(instance), "%s: the arrays must not be NULL.", function);
        return 1;
    }
    return 0;
}

/* Translate value references (time refused) into a new array; NULL if refused. */
static fmi2ValueReference *coreReferences(fmi3Instance instance, const char *function, Kind kind,
                                          const fmi3ValueReference vr[], size_t nvr) {
    fmi2ValueReference *out = (fmi2ValueReference *)malloc((nvr ? nvr : 1) * sizeof(*out));
    if (!out) {
        logError(COMP(instance), "%s: out of memory.", function);
        return NULL;
    }
    for (size_t k = 0; k < nvr; k++) {
        long r = coreReference(instance, function, kind, vr[k]);
        if (r == -2) logError(COMP(instance), "%s: the independent variable time cannot be set.",
                              function);
        if (r < 0) {
            free(out);
            return NULL;
        }
        out[k] = (fmi2ValueReference)r;
    }
    return out;
}

/* ---- common functions ---- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    CHECK(instance);
    return S3(fmi2SetDebugLogging(CORE(instance), loggingOn ? fmi2True : fmi2False, nCategories,
                                  categories));
}

/* An instance of the core of the given interface type, logging through logMessage. */
static fmi3Instance instantiate(const char *function, fmi2Type type, fmi3String instanceName,
                                fmi3String instantiationToken, fmi3String resourcePath,
                                fmi3Boolean visible, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment instanceEnvironment,
                                fmi3LogMessageCallback logMessage) {
    Instance3 *inst = (Instance3 *)calloc(1, sizeof(Instance3));
    fmi2CallbackFunctions callbacks = {0};
    if (!inst) {
        char text[128];
        snprintf(text, sizeof text, "%s: out of memory.", function);
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", text);
        return NULL;
    }
    inst->environment = instanceEnvironment;
    inst->logMessage = logMessage;
    inst->modelExchange = type == fmi2ModelExchange;
    callbacks.logger = bridgeLogger;
    callbacks.componentEnvironment = inst;
    inst->core = fmi2Instantiate(instanceName, type, instantiationToken, resourcePath, &callbacks,
                                 visible ? fmi2True : fmi2False, loggingOn ? fmi2True : fmi2False);
    if (!inst->core) {
        free(inst);
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    if (!logMessage) return NULL;
#if HAS_CLOCK
    if (!eventModeUsed || nRequiredIntermediateVariables > 0) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateCoSimulation: " MODEL_IDENTIFIER " samples when its input "
                   "clock ticks, in Event Mode: instantiate it with eventModeUsed = true (and "
                   "no intermediate variables).");
        return NULL;
    }
#else
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateCoSimulation: " MODEL_IDENTIFIER " has no event mode and no "
                   "intermediate variables (hasEventMode = false).");
        return NULL;
    }
#endif
    return instantiate("fmi3InstantiateCoSimulation", fmi2CoSimulation, instanceName,
                       instantiationToken, resourcePath, visible, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    if (!logMessage) return NULL;
#if HAS_MODEL_EXCHANGE
    return instantiate("fmi3InstantiateModelExchange", fmi2ModelExchange, instanceName,
                       instantiationToken, resourcePath, visible, loggingOn, instanceEnvironment,
                       logMessage);
#else
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn;
    logMessage(instanceEnvironment, fmi3Error, "logStatusError",
               "fmi3InstantiateModelExchange: the FMI 3 " MODEL_IDENTIFIER
               " offers Co-Simulation only.");
    return NULL;
#endif
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: the FMI 3 " MODEL_IDENTIFIER
                   " offers Co-Simulation only.");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (!instance) return;
    fmi2FreeInstance(CORE(instance));
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    CHECK(instance);
    if (fmi2SetupExperiment(CORE(instance), toleranceDefined ? fmi2True : fmi2False, tolerance,
                            startTime, stopTimeDefined ? fmi2True : fmi2False,
                            stopTime) != fmi2OK)
        return fmi3Error;
    return S3(fmi2EnterInitializationMode(CORE(instance)));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    fmi2Status status;
    CHECK(instance);
    status = fmi2ExitInitializationMode(CORE(instance));
#if HAS_CLOCK
    if (status <= fmi2Warning) { /* Co-Simulation with event mode: now in Event Mode */
        ((Instance3 *)instance)->eventMode = 1;
        ((Instance3 *)instance)->intervalRead = 0;
    }
#endif
    return S3(status);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK(instance);
    return S3(fmi2Terminate(CORE(instance)));
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    CHECK(instance);
    ((Instance3 *)instance)->eventMode = 0;
    return S3(fmi2Reset(CORE(instance)));
}

/* ---- get / set of the three types the model has ---- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    CHECK(instance);
    if (badArrays(instance, "fmi3GetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    if (fmi2GetReal(CORE(instance), NULL, 0, NULL) != fmi2OK) return fmi3Error; /* state */
    for (size_t k = 0; k < nvr; k++) {
        long r = coreReference(instance, "fmi3GetFloat64", KIND_FLOAT64, vr[k]);
        fmi2ValueReference one = (fmi2ValueReference)r;
        if (r == -1) return fmi3Error;
        if (r == -2)
            values[k] = COMP(instance)->d.time;
        else if (fmi2GetReal(CORE(instance), &one, 1, &values[k]) != fmi2OK)
            return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    fmi2ValueReference *refs;
    fmi2Status status;
    CHECK(instance);
    if (badArrays(instance, "fmi3GetInt32", vr, nvr, values, nValues)) return fmi3Error;
    refs = coreReferences(instance, "fmi3GetInt32", KIND_INT32, vr, nvr);
    if (!refs) return fmi3Error;
    status = fmi2GetInteger(CORE(instance), refs, nvr, values);
    free(refs);
    return S3(status);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    CHECK(instance);
    if (badArrays(instance, "fmi3GetBoolean", vr, nvr, values, nValues)) return fmi3Error;
    if (fmi2GetBoolean(CORE(instance), NULL, 0, NULL) != fmi2OK) return fmi3Error;
    for (size_t k = 0; k < nvr; k++) {
        long r = coreReference(instance, "fmi3GetBoolean", KIND_BOOLEAN, vr[k]);
        fmi2ValueReference one = (fmi2ValueReference)r;
        fmi2Boolean value;
        if (r < 0 || fmi2GetBoolean(CORE(instance), &one, 1, &value) != fmi2OK) return fmi3Error;
        values[k] = value ? true : false;
    }
    return fmi3OK;
}

#if HAS_CLOCK
/* A clocked input is set in Event Mode while the clock ticks (or before the simulation runs). */
static int clockedInputRefused(fmi3Instance instance, const fmi2ValueReference refs[], size_t n) {
    const Instance3 *inst = (const Instance3 *)instance;
    if (COMP(instance)->state != STATE_STEP_COMPLETE || (inst->eventMode && COMP(instance)->d.clockTicked))
        return 0;
    for (size_t k = 0; k < n; k++) {
        if (modelRealVariables[refs[k]].causality != CAUSALITY_INPUT) continue;
        logError(COMP(instance), "fmi3SetFloat64: %s is clocked: set it in Event Mode when the "
                 "clock ticks (fmi3SetClock), not in %s.", modelRealVariables[refs[k]].name,
                 inst->eventMode ? "Event Mode before the tick" : "Step Mode");
        return 1;
    }
    return 0;
}
#endif

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    fmi2ValueReference *refs;
    fmi2Status status;
    CHECK(instance);
    if (badArrays(instance, "fmi3SetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    refs = coreReferences(instance, "fmi3SetFloat64", KIND_FLOAT64, vr, nvr);
    if (!refs) return fmi3Error;
#if HAS_CLOCK
    if (clockedInputRefused(instance, refs, nvr)) {
        free(refs);
        return fmi3Error;
    }
#endif
    status = fmi2SetReal(CORE(instance), refs, nvr, values);
    free(refs);
    return S3(status);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    fmi2ValueReference *refs;
    fmi2Status status;
    CHECK(instance);
    if (badArrays(instance, "fmi3SetInt32", vr, nvr, values, nValues)) return fmi3Error;
    refs = coreReferences(instance, "fmi3SetInt32", KIND_INT32, vr, nvr);
    if (!refs) return fmi3Error;
    status = fmi2SetInteger(CORE(instance), refs, nvr, values);
    free(refs);
    return S3(status);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    fmi2ValueReference *refs;
    fmi2Boolean *converted;
    fmi2Status status = fmi2Error;
    CHECK(instance);
    if (badArrays(instance, "fmi3SetBoolean", vr, nvr, values, nValues)) return fmi3Error;
    refs = coreReferences(instance, "fmi3SetBoolean", KIND_BOOLEAN, vr, nvr);
    if (!refs) return fmi3Error;
    converted = (fmi2Boolean *)malloc((nvr ? nvr : 1) * sizeof(*converted));
    if (converted) {
        for (size_t k = 0; k < nvr; k++) converted[k] = values[k] ? fmi2True : fmi2False;
        status = fmi2SetBoolean(CORE(instance), refs, nvr, converted);
    } else {
        logError(COMP(instance), "fmi3SetBoolean: out of memory.");
    }
    free(converted);
    free(refs);
    return S3(status);
}

/* Types the model has no variable of: an empty call is fine, any reference is refused. */
#define NO_VARIABLES(function, valueType)                                                   \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,   \
                        valueType values[], size_t nValues) {                               \
        CHECK(instance);                                                                    \
        (void)vr, (void)values, (void)nValues;                                              \
        return nvr ? refuse(instance, #function, "the model has no variable of this type.")  \
                   : fmi3OK;                                                                \
    }
NO_VARIABLES(fmi3GetFloat32, fmi3Float32)
NO_VARIABLES(fmi3GetInt8, fmi3Int8)
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLES(fmi3GetInt16, fmi3Int16)
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLES(fmi3GetInt64, fmi3Int64)
NO_VARIABLES(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLES(fmi3GetString, fmi3String)
NO_VARIABLES(fmi3SetFloat32, const fmi3Float32)
NO_VARIABLES(fmi3SetInt8, const fmi3Int8)
NO_VARIABLES(fmi3SetUInt8, const fmi3UInt8)
NO_VARIABLES(fmi3SetInt16, const fmi3Int16)
NO_VARIABLES(fmi3SetUInt16, const fmi3UInt16)
NO_VARIABLES(fmi3SetUInt32, const fmi3UInt32)
NO_VARIABLES(fmi3SetInt64, const fmi3Int64)
NO_VARIABLES(fmi3SetUInt64, const fmi3UInt64)
NO_VARIABLES(fmi3SetString, const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    CHECK(instance);
    (void)vr, (void)valueSizes, (void)values, (void)nValues;
    return nvr ? refuse(instance, "fmi3GetBinary", "the model has no Binary variable.") : fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    CHECK(instance);
    (void)vr, (void)valueSizes, (void)values, (void)nValues;
    return nvr ? refuse(instance, "fmi3SetBinary", "the model has no Binary variable.") : fmi3OK;
}

#if HAS_CLOCK
/* 1 if every reference is the clock's (else logged). */
static int onlyTheClock(fmi3Instance instance, const char *function,
                        const fmi3ValueReference vr[], size_t nvr, const void *values) {
    if (nvr > 0 && (!vr || !values)) {
        logError(COMP(instance), "%s: the arrays must not be NULL.", function);
        return 0;
    }
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] != VR3_CLOCK) {
            logError(COMP(instance), "%s: %u is not a valid value reference of a clock (the "
                     "clock is %u).", function, (unsigned)vr[k], (unsigned)VR3_CLOCK);
            return 0;
        }
    }
    return 1;
}

/* The interval is known once initialized (intervalVariability = fixed). */
static int clockRunning(fmi3Instance instance, const char *function) {
    if (COMP(instance)->state == STATE_STEP_COMPLETE) return 1;
    logError(COMP(instance), "%s: the clock runs after fmi3ExitInitializationMode only.", function);
    return 0;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    CHECK(instance);
    (void)vr, (void)values;
    return nvr ? refuse(instance, "fmi3GetClock", "the clock is an input clock: the importer "
                        "sets it (fmi3SetClock).")
               : fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    CHECK(instance);
    if (!onlyTheClock(instance, "fmi3SetClock", vr, nvr, values)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (!clockRunning(instance, "fmi3SetClock")) return fmi3Error;
    if (!((Instance3 *)instance)->eventMode)
        return refuse(instance, "fmi3SetClock", "a clock ticks in Event Mode only "
                      "(fmi3EnterEventMode first).");
    for (size_t k = 0; k < nvr; k++) COMP(instance)->d.clockTicked = values[k] ? 1 : 0;
    COMP(instance)->d.valuesDirty = 1; /* the outputs of this sample are computed on get */
    return fmi3OK;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    Instance3 *inst = (Instance3 *)instance;
    CHECK(instance);
    if (!onlyTheClock(instance, "fmi3GetIntervalDecimal", vr, nvr, intervals)) return fmi3Error;
    if (nvr > 0 && !qualifiers)
        return refuse(instance, "fmi3GetIntervalDecimal", "qualifiers must not be NULL.");
    if (nvr > 0 && !clockRunning(instance, "fmi3GetIntervalDecimal")) return fmi3Error;
    for (size_t k = 0; k < nvr; k++) {
        intervals[k] = COMP(instance)->d.r[CLOCK_INTERVAL_VR];
        qualifiers[k] = inst->intervalRead ? fmi3IntervalUnchanged : fmi3IntervalChanged;
    }
    if (nvr > 0) inst->intervalRead = 1;
    return fmi3OK;
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    CHECK(instance);
    if (!onlyTheClock(instance, "fmi3GetShiftDecimal", vr, nvr, shifts)) return fmi3Error;
    for (size_t k = 0; k < nvr; k++) shifts[k] = 0.0;
    return fmi3OK;
}
#else
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    CHECK(instance);
    (void)vr, (void)values;
    return nvr ? refuse(instance, "fmi3GetClock", "the model has no clock.") : fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    CHECK(instance);
    (void)vr, (void)values;
    return nvr ? refuse(instance, "fmi3SetClock", "the model has no clock.") : fmi3OK;
}
#endif

/* ---- Co-Simulation ---- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    fmi2Status status;
    CHECK(instance);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return refuse(instance, "fmi3DoStep", "the output arguments must not be NULL.");
#if HAS_CLOCK
    if (((Instance3 *)instance)->eventMode)
        return refuse(instance, "fmi3DoStep", "in Event Mode: call fmi3EnterStepMode first.");
#endif
    status = fmi2DoStep(CORE(instance), currentCommunicationPoint, communicationStepSize,
                        noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = COMP(instance)->d.time;
    return S3(status);
}

#if HAS_CLOCK
/* Event Mode <-> Step Mode of Co-Simulation with event mode (FMI 3.0 section 4.2). */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CHECK(instance);
    if (COMP(instance)->state != STATE_STEP_COMPLETE || !((Instance3 *)instance)->eventMode)
        return refuse(instance, "fmi3EnterStepMode", "only in Event Mode.");
    ((Instance3 *)instance)->eventMode = 0;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CHECK(instance);
    if (COMP(instance)->state != STATE_STEP_COMPLETE || ((Instance3 *)instance)->eventMode)
        return refuse(instance, "fmi3EnterEventMode", "only in Step Mode.");
    ((Instance3 *)instance)->eventMode = 1;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    CHECK(instance);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsChanged || !valuesChanged ||
        !nextEventTimeDefined || !nextEventTime)
        return refuse(instance, "fmi3UpdateDiscreteStates",
                      "the output arguments must not be NULL.");
    if (COMP(instance)->state != STATE_STEP_COMPLETE || !((Instance3 *)instance)->eventMode)
        return refuse(instance, "fmi3UpdateDiscreteStates", "only in Event Mode.");
    /* the sample is computed when its outputs are read; the clock is the importer's */
    *discreteStatesNeedUpdate = false;
    *terminateSimulation = false;
    *nominalsChanged = false;
    *valuesChanged = false;
    *nextEventTimeDefined = false;
    *nextEventTime = 0.0;
    return fmi3OK;
}
#else
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return refuse(instance, "fmi3EnterStepMode", "there is no event mode (hasEventMode = false).");
}
#endif

#if HAS_MODEL_EXCHANGE
#define ME_ONLY(instance, function)                                                         \
    CHECK(instance);                                                                        \
    if (!((Instance3 *)(instance))->modelExchange)                                          \
        return refuse(instance, function, "only in Model Exchange (Co-Simulation has no event " \
                      "mode: hasEventMode = false).")
#define ME_FLAG(flag) ((flag) ? true : false)

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    ME_ONLY(instance, "fmi3EnterEventMode");
    return S3(fmi2EnterEventMode(CORE(instance)));
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    fmi2EventInfo info = {0};
    fmi2Status status;
    ME_ONLY(instance, "fmi3UpdateDiscreteStates");
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsChanged || !valuesChanged ||
        !nextEventTimeDefined || !nextEventTime)
        return refuse(instance, "fmi3UpdateDiscreteStates",
                      "the output arguments must not be NULL.");
    status = fmi2NewDiscreteStates(CORE(instance), &info);
    if (status > fmi2Warning) return S3(status);
    *discreteStatesNeedUpdate = ME_FLAG(info.newDiscreteStatesNeeded);
    *terminateSimulation = ME_FLAG(info.terminateSimulation);
    *nominalsChanged = ME_FLAG(info.nominalsOfContinuousStatesChanged);
    *valuesChanged = ME_FLAG(info.valuesOfContinuousStatesChanged);
    *nextEventTimeDefined = ME_FLAG(info.nextEventTimeDefined);
    *nextEventTime = info.nextEventTime;
    return S3(status);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    ME_ONLY(instance, "fmi3EnterContinuousTimeMode");
    return S3(fmi2EnterContinuousTimeMode(CORE(instance)));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    fmi2Boolean enter = fmi2False, terminate = fmi2False;
    fmi2Status status;
    ME_ONLY(instance, "fmi3CompletedIntegratorStep");
    if (!enterEventMode || !terminateSimulation)
        return refuse(instance, "fmi3CompletedIntegratorStep",
                      "the output arguments must not be NULL.");
    status = fmi2CompletedIntegratorStep(
        CORE(instance), noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False, &enter,
        &terminate);
    if (status > fmi2Warning) return S3(status);
    *enterEventMode = ME_FLAG(enter);
    *terminateSimulation = ME_FLAG(terminate);
    return S3(status);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    ME_ONLY(instance, "fmi3SetTime");
    return S3(fmi2SetTime(CORE(instance), time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    ME_ONLY(instance, "fmi3SetContinuousStates");
    return S3(fmi2SetContinuousStates(CORE(instance), x, nx));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[],
                                             size_t nx) {
    ME_ONLY(instance, "fmi3GetContinuousStateDerivatives");
    return S3(fmi2GetDerivatives(CORE(instance), dx, nx));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 indicators[], size_t n) {
    ME_ONLY(instance, "fmi3GetEventIndicators");
    return S3(fmi2GetEventIndicators(CORE(instance), indicators, n));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    ME_ONLY(instance, "fmi3GetContinuousStates");
    return S3(fmi2GetContinuousStates(CORE(instance), x, nx));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nx) {
    ME_ONLY(instance, "fmi3GetNominalsOfContinuousStates");
    return S3(fmi2GetNominalsOfContinuousStates(CORE(instance), nominals, nx));
}

/* The sizes: NX continuous states, no event indicators (any instance, any state). */
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    CHECK(instance);
    if (!n) return refuse(instance, "fmi3GetNumberOfEventIndicators", "n must not be NULL.");
    *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    CHECK(instance);
    if (!n) return refuse(instance, "fmi3GetNumberOfContinuousStates", "n must not be NULL.");
    *n = NX;
    return fmi3OK;
}
#elif !HAS_CLOCK
fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return refuse(instance, "fmi3EnterEventMode", "there is no event mode (hasEventMode = false).");
}
#endif

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues;
    return refuse(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0.");
}

/* ---- FMU state ---- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state) {
    CHECK(instance);
    return S3(fmi2GetFMUstate(CORE(instance), state));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) {
    CHECK(instance);
    return S3(fmi2SetFMUstate(CORE(instance), state));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state) {
    CHECK(instance);
    return S3(fmi2FreeFMUstate(CORE(instance), state));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size) {
    CHECK(instance);
    return S3(fmi2SerializedFMUstateSize(CORE(instance), state, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state,
                                 fmi3Byte serializedState[], size_t size) {
    CHECK(instance);
    return S3(fmi2SerializeFMUstate(CORE(instance), state, (fmi2Byte *)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *state) {
    CHECK(instance);
    return S3(fmi2DeSerializeFMUstate(CORE(instance), (const fmi2Byte *)serializedState, size,
                                      state));
}

/* ---- not provided: dependencies, derivatives, clocks, SE (and ME without the model's) ---- */

#define NOT_PROVIDED(function, why, ...)                                                    \
    fmi3Status function(fmi3Instance instance, __VA_ARGS__) { return refuse(instance, #function, why); }
#define NOT_PROVIDED0(function, why)                                                        \
    fmi3Status function(fmi3Instance instance) { return refuse(instance, #function, why); }

static const char NO_STRUCTURE[] = "variable dependencies are given in modelDescription.xml only.";
static const char NO_DERIVATIVES[] = "directional and adjoint derivatives are not provided.";
static const char NO_CLOCKS[] = "the model has no clocks (plain Co-Simulation).";
#if !HAS_MODEL_EXCHANGE
static const char CS_ONLY[] = "the FMI 3 model offers Co-Simulation only.";
#endif

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
NOT_PROVIDED(fmi3GetNumberOfVariableDependencies, NO_STRUCTURE, fmi3ValueReference vr,
             size_t *n)
NOT_PROVIDED(fmi3GetVariableDependencies, NO_STRUCTURE, fmi3ValueReference dependent,
             size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
             size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
             size_t nDependencies)
NOT_PROVIDED(fmi3GetDirectionalDerivative, NO_DERIVATIVES, const fmi3ValueReference unknowns[],
             size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
             const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
             size_t nSensitivity)
NOT_PROVIDED(fmi3GetAdjointDerivative, NO_DERIVATIVES, const fmi3ValueReference unknowns[],
             size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
             const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
             size_t nSensitivity)
NOT_PROVIDED0(fmi3EnterConfigurationMode, "there are no structural parameters.")
NOT_PROVIDED0(fmi3ExitConfigurationMode, "there are no structural parameters.")
#if !HAS_CLOCK
NOT_PROVIDED(fmi3GetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr,
             fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
#endif
NOT_PROVIDED(fmi3GetIntervalFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr,
             fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
#if !HAS_CLOCK
NOT_PROVIDED(fmi3GetShiftDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr,
             fmi3Float64 shifts[])
#endif
NOT_PROVIDED(fmi3GetShiftFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr,
             fmi3UInt64 counters[], fmi3UInt64 resolutions[])
NOT_PROVIDED(fmi3SetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr,
             const fmi3Float64 intervals[])
NOT_PROVIDED(fmi3SetIntervalFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr,
             const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
NOT_PROVIDED(fmi3SetShiftDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr,
             const fmi3Float64 shifts[])
NOT_PROVIDED(fmi3SetShiftFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr,
             const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
NOT_PROVIDED0(fmi3EvaluateDiscreteStates, NO_CLOCKS)
#if !HAS_MODEL_EXCHANGE && !HAS_CLOCK
NOT_PROVIDED(fmi3UpdateDiscreteStates, CS_ONLY, fmi3Boolean *discreteStatesNeedUpdate,
             fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged,
             fmi3Boolean *valuesChanged, fmi3Boolean *nextEventTimeDefined,
             fmi3Float64 *nextEventTime)
#endif
#if !HAS_MODEL_EXCHANGE
NOT_PROVIDED0(fmi3EnterContinuousTimeMode, CS_ONLY)
NOT_PROVIDED(fmi3CompletedIntegratorStep, CS_ONLY, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
             fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
NOT_PROVIDED(fmi3SetTime, CS_ONLY, fmi3Float64 time)
NOT_PROVIDED(fmi3SetContinuousStates, CS_ONLY, const fmi3Float64 x[], size_t nx)
NOT_PROVIDED(fmi3GetContinuousStateDerivatives, CS_ONLY, fmi3Float64 dx[], size_t nx)
NOT_PROVIDED(fmi3GetEventIndicators, CS_ONLY, fmi3Float64 indicators[], size_t n)
NOT_PROVIDED(fmi3GetContinuousStates, CS_ONLY, fmi3Float64 x[], size_t nx)
NOT_PROVIDED(fmi3GetNominalsOfContinuousStates, CS_ONLY, fmi3Float64 nominals[], size_t nx)
NOT_PROVIDED(fmi3GetNumberOfEventIndicators, CS_ONLY, size_t *n)
NOT_PROVIDED(fmi3GetNumberOfContinuousStates, CS_ONLY, size_t *n)
#endif
NOT_PROVIDED(fmi3ActivateModelPartition, "there is no Scheduled Execution.",
             fmi3ValueReference clockReference,
             fmi3Float64 activationTime)
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
