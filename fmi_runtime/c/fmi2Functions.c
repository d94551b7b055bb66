/*
 * fmi2Functions.c -- the shared FMI 2.0 runtime (Model Exchange and
 * Co-Simulation) of the project's FMUs.  The model specific parts are behind
 * the interface documented in model.h.
 */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#if FMI_VERSION == 2
#include "fmi2Functions.h" /* exports the fmi2 functions; under FMI 3 they stay hidden */
#else
#define fmi2Version "2.0"
#endif

#ifndef DEFAULT_INTEGRATOR_TOLERANCE
#define DEFAULT_INTEGRATOR_TOLERANCE 1e-10
#endif
/* The step limit of a model without VR_INTEGRATOR_MAX_STEPS (the plants have that
 * parameter: its default is plants.c_model.DEFAULT_MAX_STEPS). */
#ifndef DEFAULT_INTEGRATOR_MAX_STEPS
#define DEFAULT_INTEGRATOR_MAX_STEPS 100000
#endif

/* ------------------------------------------------------------------------ */
/* logging                                                                   */
/* ------------------------------------------------------------------------ */

static const char *const LOG_CATEGORIES[] = {"logStatusError", "logStatusWarning", "logInfo"};
#define N_LOG_CATEGORIES (sizeof(LOG_CATEGORIES) / sizeof(LOG_CATEGORIES[0]))

static void logMessage(ModelInstance *comp, fmi2Status status, const char *category,
                       const char *fmt, va_list args) {
    char text[1024];
    char escaped[2 * sizeof(text)];
    size_t j = 0;
    if (!comp || !comp->logger) return;
    vsnprintf(text, sizeof(text), fmt, args);
    /* the logger takes a format string: protect '%' in the final text */
    for (size_t i = 0; text[i] && j + 2 < sizeof(escaped); i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    comp->logger(comp->componentEnvironment, comp->instanceName, status, category, escaped);
}

void logError(ModelInstance *comp, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    logMessage(comp, fmi2Error, "logStatusError", fmt, args);
    va_end(args);
}

void logWarning(ModelInstance *comp, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    logMessage(comp, fmi2Warning, "logStatusWarning", fmt, args);
    va_end(args);
}

void logInfo(ModelInstance *comp, const char *fmt, ...) {
    va_list args;
    if (!comp || !comp->loggingOn) return;
    va_start(args, fmt);
    logMessage(comp, fmi2OK, "logInfo", fmt, args);
    va_end(args);
}

/* ------------------------------------------------------------------------ */
/* state machine and argument checks                                         */
/* ------------------------------------------------------------------------ */

#define ANY_STATE                                                                           \
    (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP_COMPLETE | STATE_EVENT |        \
     STATE_CONTINUOUS_TIME | STATE_TERMINATED | STATE_ERROR)
#define RUNNING (STATE_STEP_COMPLETE | STATE_EVENT | STATE_CONTINUOUS_TIME)
#define MASK_GET (STATE_INITIALIZATION | RUNNING | STATE_TERMINATED | STATE_ERROR)
#define MASK_SET (STATE_INSTANTIATED | STATE_INITIALIZATION | RUNNING)

static const char *stateName(FmiState s) {
    switch (s) {
    case STATE_INSTANTIATED: return "Instantiated";
    case STATE_INITIALIZATION: return "Initialization Mode";
    case STATE_STEP_COMPLETE: return "Step Complete";
    case STATE_EVENT: return "Event Mode";
    case STATE_CONTINUOUS_TIME: return "Continuous-Time Mode";
    case STATE_TERMINATED: return "Terminated";
    case STATE_ERROR: return "Error";
    }
    return "unknown";
}

/* NULL instance: nothing can be logged, just refuse. */
#define CHECK_INSTANCE(c)                                                                   \
    ModelInstance *comp = (ModelInstance *)(c);                                             \
    if (!comp) return fmi2Error

static int badState(ModelInstance *comp, const char *function, int allowed) {
    if (comp->state & allowed) return 0;
    logError(comp, "%s must not be called in state %s.", function, stateName(comp->state));
    return 1;
}

static int badType(ModelInstance *comp, const char *function, fmi2Type required) {
    if (comp->type == required) return 0;
    logError(comp, "%s is only available for %s.", function,
             required == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
    return 1;
}

static int nullArgument(ModelInstance *comp, const char *function, const char *arg,
                        const void *p) {
    if (p) return 0;
    logError(comp, "%s: argument %s must not be NULL.", function, arg);
    return 1;
}

static const VariableInfo *variableTable(char type, size_t *n) {
    switch (type) {
    case 'r': *n = N_REALS; return modelRealVariables;
    case 'i': *n = N_INTEGERS; return modelIntegerVariables;
    default: *n = N_BOOLEANS; return modelBooleanVariables;
    }
}

static const char *typeName(char type) {
    return type == 'r' ? "Real" : type == 'i' ? "Integer" : "Boolean";
}

/* Check the value references of a get/set call. */
static int badReferences(ModelInstance *comp, const char *function, char type,
                         const fmi2ValueReference vr[], size_t nvr) {
    size_t n;
    variableTable(type, &n);
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] >= n) {
            logError(comp, "%s: %u is not a valid value reference of a %s variable.", function,
                     (unsigned)vr[k], typeName(type));
            return 1;
        }
    }
    return 0;
}

/* FMI 2.0 section 2.2.7: which variables fmi2SetXXX may change in which state. */
static int maySet(const ModelInstance *comp, const VariableInfo *v) {
    if (v->variability == VARIABILITY_CONSTANT) return 0;
    switch (comp->state) {
    case STATE_INSTANTIATED:
        return v->initial == INITIAL_EXACT || v->initial == INITIAL_APPROX ||
               v->causality == CAUSALITY_INPUT;
    case STATE_INITIALIZATION:
        return v->initial == INITIAL_EXACT || v->causality == CAUSALITY_INPUT;
    case STATE_STEP_COMPLETE:
    case STATE_EVENT:
        return v->causality == CAUSALITY_INPUT ||
               (v->causality == CAUSALITY_PARAMETER && v->variability == VARIABILITY_TUNABLE);
    case STATE_CONTINUOUS_TIME:
        return v->causality == CAUSALITY_INPUT && v->variability == VARIABILITY_CONTINUOUS;
    default:
        return 0;
    }
}

static int badPermissions(ModelInstance *comp, const char *function, char type,
                          const fmi2ValueReference vr[], size_t nvr) {
    size_t n;
    const VariableInfo *table = variableTable(type, &n);
    for (size_t k = 0; k < nvr; k++) {
        const VariableInfo *v = &table[vr[k]];
        if (!maySet(comp, v)) {
            if (v->calculatedFrom && v->calculatedFrom[0] &&
                (comp->state & (STATE_INSTANTIATED | STATE_INITIALIZATION)))
                logError(comp, "%s: variable %s (value reference %u) must not be set in state "
                               "%s: its initial value is calculated from %s; set %s instead.",
                         function, v->name, (unsigned)vr[k], stateName(comp->state),
                         v->calculatedFrom, v->calculatedFrom);
            else
                logError(comp, "%s: variable %s (value reference %u) must not be set in state %s.",
                         function, v->name, (unsigned)vr[k], stateName(comp->state));
            return 1;
        }
    }
    return 0;
}

static int outOfRange(const VariableInfo *v, double value) {
    return !(value >= v->min && value <= v->max);
}

static void logRange(ModelInstance *comp, const VariableInfo *v, double value) {
    const char *kind = v->causality == CAUSALITY_PARAMETER ? "parameter" : "variable";
    logError(comp, "%s %s = %g is out of range: allowed range is [%g, %g].", kind, v->name, value,
             v->min, v->max);
}

/* Range check of all Real parameters, then the model's own checks. */
static fmi2Status checkParameters(ModelInstance *comp) {
    for (size_t k = 0; k < N_REALS; k++) {
        const VariableInfo *v = &modelRealVariables[k];
        if (v->causality == CAUSALITY_PARAMETER && outOfRange(v, comp->d.r[k])) {
            logRange(comp, v, comp->d.r[k]);
            return fmi2Error;
        }
    }
#ifdef VR_INTEGRATOR_MAX_STEPS
    {
        const double limit = comp->d.r[VR_INTEGRATOR_MAX_STEPS];
        if (limit != floor(limit)) {
            logError(comp, "parameter %s = %g must be a whole number of steps.",
                     modelRealVariables[VR_INTEGRATOR_MAX_STEPS].name, limit);
            return fmi2Error;
        }
    }
#endif
    return validateParameters(comp);
}

static int allRealsFinite(ModelInstance *comp, const char *function) {
    for (size_t k = 0; k < N_REALS; k++) {
        if (!isfinite(comp->d.r[k])) {
            logError(comp, "%s: variable %s became %g.", function, modelRealVariables[k].name,
                     comp->d.r[k]);
            return 0;
        }
    }
    return 1;
}

static void updateValues(ModelInstance *comp) {
    if (comp->d.valuesDirty) {
#if HAS_CALCULATED_START
        if (comp->state == STATE_INITIALIZATION) calculateStartValues(comp);
#endif
        calculateValues(comp);
        comp->d.valuesDirty = 0;
    }
}

/* ------------------------------------------------------------------------ */
/* common functions                                                          */
/* ------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    CHECK_INSTANCE(c);
    if (nCategories > 0 && nullArgument(comp, "fmi2SetDebugLogging", "categories", categories))
        return fmi2Error;
    for (size_t k = 0; k < nCategories; k++) {
        int known = 0;
        for (size_t j = 0; j < N_LOG_CATEGORIES; j++)
            if (categories[k] && strcmp(categories[k], LOG_CATEGORIES[j]) == 0) known = 1;
        if (!known) {
            logError(comp, "fmi2SetDebugLogging: unknown log category \"%s\".",
                     categories[k] ? categories[k] : "(null)");
            return fmi2Error;
        }
    }
    comp->loggingOn = loggingOn ? fmi2True : fmi2False;
    return fmi2OK;
}

static void resetInstance(ModelInstance *comp) {
    memset(&comp->d, 0, sizeof(comp->d));
    comp->state = STATE_INSTANTIATED;
    comp->startTime = 0.0;
    comp->stopTimeDefined = fmi2False;
    comp->stopTime = 0.0;
    setStartValues(comp);
    comp->d.valuesDirty = 1;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    ModelInstance tmp;
    ModelInstance *comp;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    memset(&tmp, 0, sizeof(tmp));
    tmp.logger = functions->logger;
    tmp.componentEnvironment = functions->componentEnvironment;
    tmp.instanceName = (char *)(instanceName ? instanceName : "?");
    if (!instanceName || !instanceName[0]) {
        logError(&tmp, "fmi2Instantiate: missing instance name.");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        logError(&tmp, "fmi2Instantiate: wrong GUID %s, expected %s.",
                 fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    if (fmuType == fmi2ModelExchange ? !HAS_MODEL_EXCHANGE : fmuType != fmi2CoSimulation) {
        logError(&tmp, "fmi2Instantiate: %s does not support this interface type.",
                 MODEL_IDENTIFIER);
        return NULL;
    }
    comp = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (comp) comp->instanceName = (char *)malloc(strlen(instanceName) + 1);
    if (!comp || !comp->instanceName) {
        free(comp);
        logError(&tmp, "fmi2Instantiate: out of memory.");
        return NULL;
    }
    strcpy(comp->instanceName, instanceName);
    comp->type = fmuType;
    comp->logger = functions->logger;
    comp->componentEnvironment = functions->componentEnvironment;
    comp->loggingOn = loggingOn ? fmi2True : fmi2False;
    resetInstance(comp);
    logInfo(comp, "fmi2Instantiate: instantiated %s.", MODEL_IDENTIFIER);
    return comp;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!comp) return;
    free(comp->instanceName);
    free(comp);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    CHECK_INSTANCE(c);
    (void)toleranceDefined;
    (void)tolerance;
    if (badState(comp, "fmi2SetupExperiment", STATE_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))) {
        logError(comp, "fmi2SetupExperiment: invalid start time %g or stop time %g.", startTime,
                 stopTime);
        return fmi2Error;
    }
    comp->startTime = startTime;
    comp->stopTimeDefined = stopTimeDefined ? fmi2True : fmi2False;
    comp->stopTime = stopTime;
    comp->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (badState(comp, "fmi2EnterInitializationMode", STATE_INSTANTIATED)) return fmi2Error;
    comp->d.time = comp->startTime;
    comp->d.valuesDirty = 1;
    comp->state = STATE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (badState(comp, "fmi2ExitInitializationMode", STATE_INITIALIZATION)) return fmi2Error;
    if (checkParameters(comp) > fmi2Warning) return fmi2Error; /* stays in initialization */
#if HAS_CALCULATED_START
    calculateStartValues(comp);
#endif
    calculateValues(comp);
    comp->d.valuesDirty = 0;
    if (!allRealsFinite(comp, "fmi2ExitInitializationMode")) {
        comp->state = STATE_ERROR;
        return fmi2Error;
    }
    comp->state = comp->type == fmi2CoSimulation ? STATE_STEP_COMPLETE : STATE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_INSTANCE(c);
    if (badState(comp, "fmi2Terminate", RUNNING)) return fmi2Error;
    comp->state = STATE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK_INSTANCE(c);
    resetInstance(comp);
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* get / set                                                                 */
/* ------------------------------------------------------------------------ */

static fmi2Status prepareGet(ModelInstance *comp, const char *function, char type,
                             const fmi2ValueReference vr[], size_t nvr, const void *value) {
    if (badState(comp, function, MASK_GET)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (nullArgument(comp, function, "vr", vr) || nullArgument(comp, function, "value", value))
        return fmi2Error;
    if (badReferences(comp, function, type, vr, nvr)) return fmi2Error;
    if (comp->state != STATE_ERROR) updateValues(comp);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    CHECK_INSTANCE(c);
    if (prepareGet(comp, "fmi2GetReal", 'r', vr, nvr, value) != fmi2OK) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        value[k] = comp->d.r[vr[k]];
        if (!isfinite(value[k])) {
            logError(comp, "fmi2GetReal: variable %s is %g.", modelRealVariables[vr[k]].name,
                     value[k]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    CHECK_INSTANCE(c);
    if (prepareGet(comp, "fmi2GetInteger", 'i', vr, nvr, value) != fmi2OK) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) value[k] = comp->d.i[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    if (prepareGet(comp, "fmi2GetBoolean", 'b', vr, nvr, value) != fmi2OK) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) value[k] = comp->d.b[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)vr;
    (void)value;
    if (badState(comp, "fmi2GetString", MASK_GET)) return fmi2Error;
    if (nvr > 0) {
        logError(comp, "fmi2GetString: the model has no String variables.");
        return fmi2Error;
    }
    return fmi2OK;
}

static fmi2Status prepareSet(ModelInstance *comp, const char *function, char type,
                             const fmi2ValueReference vr[], size_t nvr, const void *value) {
    if (badState(comp, function, MASK_SET)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (nullArgument(comp, function, "vr", vr) || nullArgument(comp, function, "value", value))
        return fmi2Error;
    if (badReferences(comp, function, type, vr, nvr)) return fmi2Error;
    if (badPermissions(comp, function, type, vr, nvr)) return fmi2Error;
    return fmi2OK;
}

/* After initialization a tunable parameter change must pass validation again. */
static int changesParameters(const fmi2ValueReference vr[], size_t nvr, const VariableInfo *t) {
    for (size_t k = 0; k < nvr; k++)
        if (t[vr[k]].causality == CAUSALITY_PARAMETER) return 1;
    return 0;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    CHECK_INSTANCE(c);
    if (prepareSet(comp, "fmi2SetReal", 'r', vr, nvr, value) != fmi2OK) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        const VariableInfo *v = &modelRealVariables[vr[k]];
        if (!isfinite(value[k])) {
            logError(comp, "fmi2SetReal: refusing non-finite value %g for %s.", value[k], v->name);
            return fmi2Error;
        }
        if (v->causality == CAUSALITY_INPUT && outOfRange(v, value[k])) {
            logRange(comp, v, value[k]);
            return fmi2Error;
        }
    }
    if ((comp->state & RUNNING) && changesParameters(vr, nvr, modelRealVariables)) {
        ModelData saved = comp->d;
        for (size_t k = 0; k < nvr; k++) comp->d.r[vr[k]] = value[k];
        if (checkParameters(comp) > fmi2Warning) {
            comp->d = saved;
            return fmi2Error;
        }
    }
    for (size_t k = 0; k < nvr; k++) comp->d.r[vr[k]] = value[k];
    comp->d.valuesDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    CHECK_INSTANCE(c);
    if (prepareSet(comp, "fmi2SetInteger", 'i', vr, nvr, value) != fmi2OK) return fmi2Error;
    if ((comp->state & RUNNING) && changesParameters(vr, nvr, modelIntegerVariables)) {
        ModelData saved = comp->d;
        for (size_t k = 0; k < nvr; k++) comp->d.i[vr[k]] = value[k];
        if (checkParameters(comp) > fmi2Warning) {
            comp->d = saved;
            return fmi2Error;
        }
    }
    for (size_t k = 0; k < nvr; k++) comp->d.i[vr[k]] = value[k];
    comp->d.valuesDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    CHECK_INSTANCE(c);
    if (prepareSet(comp, "fmi2SetBoolean", 'b', vr, nvr, value) != fmi2OK) return fmi2Error;
    if ((comp->state & RUNNING) && changesParameters(vr, nvr, modelBooleanVariables)) {
        ModelData saved = comp->d;
        for (size_t k = 0; k < nvr; k++) comp->d.b[vr[k]] = value[k] ? fmi2True : fmi2False;
        if (checkParameters(comp) > fmi2Warning) {
            comp->d = saved;
            return fmi2Error;
        }
    }
    for (size_t k = 0; k < nvr; k++) comp->d.b[vr[k]] = value[k] ? fmi2True : fmi2False;
    comp->d.valuesDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    CHECK_INSTANCE(c);
    (void)vr;
    (void)value;
    if (badState(comp, "fmi2SetString", MASK_SET)) return fmi2Error;
    if (nvr > 0) {
        logError(comp, "fmi2SetString: the model has no String variables.");
        return fmi2Error;
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* FMU state                                                                 */
/* ------------------------------------------------------------------------ */

#define STATE_MAGIC "FMIRT-1"

typedef struct {
    char magic[8];
    char guid[64];
    ModelData d;
} SavedState;

static SavedState *newSavedState(void) {
    SavedState *s = (SavedState *)calloc(1, sizeof(SavedState));
    if (!s) return NULL;
    memcpy(s->magic, STATE_MAGIC, sizeof(STATE_MAGIC));
    strncpy(s->guid, MODEL_GUID, sizeof(s->guid) - 1);
    return s;
}

static int badSavedState(ModelInstance *comp, const char *function, const SavedState *s) {
    if (s && memcmp(s->magic, STATE_MAGIC, sizeof(STATE_MAGIC)) == 0 &&
        strncmp(s->guid, MODEL_GUID, sizeof(s->guid) - 1) == 0)
        return 0;
    logError(comp, "%s: the FMU state does not belong to %s.", function, MODEL_IDENTIFIER);
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c);
    SavedState *s;
    if (badState(comp, "fmi2GetFMUstate", ANY_STATE)) return fmi2Error;
    if (nullArgument(comp, "fmi2GetFMUstate", "FMUstate", FMUstate)) return fmi2Error;
    s = (SavedState *)*FMUstate;
    if (!s) {
        s = newSavedState();
        if (!s) {
            logError(comp, "fmi2GetFMUstate: out of memory.");
            return fmi2Error;
        }
    } else if (badSavedState(comp, "fmi2GetFMUstate", s)) {
        return fmi2Error;
    }
    s->d = comp->d;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK_INSTANCE(c);
    if (badState(comp, "fmi2SetFMUstate", ANY_STATE & ~STATE_ERROR)) return fmi2Error;
    if (badSavedState(comp, "fmi2SetFMUstate", (const SavedState *)FMUstate)) return fmi2Error;
    comp->d = ((const SavedState *)FMUstate)->d;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c);
    if (nullArgument(comp, "fmi2FreeFMUstate", "FMUstate", FMUstate)) return fmi2Error;
    if (*FMUstate && badSavedState(comp, "fmi2FreeFMUstate", (const SavedState *)*FMUstate))
        return fmi2Error;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    CHECK_INSTANCE(c);
    if (badSavedState(comp, "fmi2SerializedFMUstateSize", (const SavedState *)FMUstate) ||
        nullArgument(comp, "fmi2SerializedFMUstateSize", "size", size))
        return fmi2Error;
    *size = sizeof(SavedState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serialized[],
                                 size_t size) {
    CHECK_INSTANCE(c);
    if (badSavedState(comp, "fmi2SerializeFMUstate", (const SavedState *)FMUstate) ||
        nullArgument(comp, "fmi2SerializeFMUstate", "serializedState", serialized))
        return fmi2Error;
    if (size < sizeof(SavedState)) {
        logError(comp, "fmi2SerializeFMUstate: buffer of %lu bytes is too small.",
                 (unsigned long)size);
        return fmi2Error;
    }
    memcpy(serialized, FMUstate, sizeof(SavedState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serialized[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c);
    SavedState *s;
    if (nullArgument(comp, "fmi2DeSerializeFMUstate", "serializedState", serialized) ||
        nullArgument(comp, "fmi2DeSerializeFMUstate", "FMUstate", FMUstate))
        return fmi2Error;
    if (size != sizeof(SavedState) ||
        badSavedState(comp, "fmi2DeSerializeFMUstate", (const SavedState *)serialized))
        return fmi2Error;
    s = (SavedState *)malloc(sizeof(SavedState));
    if (!s) {
        logError(comp, "fmi2DeSerializeFMUstate: out of memory.");
        return fmi2Error;
    }
    memcpy(s, serialized, sizeof(SavedState));
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    CHECK_INSTANCE(c);
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown;
    (void)dvUnknown;
    logError(comp, "fmi2GetDirectionalDerivative is not provided.");
    return fmi2Error;
}

/* ------------------------------------------------------------------------ */
/* embedded solver: Dormand-Prince 5(4) with error control                    */
/* ------------------------------------------------------------------------ */

#if NX > 0 && !HAS_DO_STEP

static void loadStates(ModelInstance *comp, const fmi2Real x[]) {
    for (size_t k = 0; k < NX; k++) comp->d.r[modelStateVRs[k]] = x[k];
}

static void derivativesAt(ModelInstance *comp, fmi2Real t, const fmi2Real x[], fmi2Real dx[]) {
    comp->d.time = t;
    loadStates(comp, x);
    getDerivatives(comp, dx);
}

static double integratorTolerance(ModelInstance *comp) {
#ifdef VR_INTEGRATOR_TOLERANCE
    return comp->d.r[VR_INTEGRATOR_TOLERANCE];
#else
    (void)comp;
    return DEFAULT_INTEGRATOR_TOLERANCE;
#endif
}

/* The most internal steps in one communication step (a whole number >= 1). */
static long integratorMaxSteps(ModelInstance *comp) {
#ifdef VR_INTEGRATOR_MAX_STEPS
    return (long)comp->d.r[VR_INTEGRATOR_MAX_STEPS];
#else
    (void)comp;
    return DEFAULT_INTEGRATOR_MAX_STEPS;
#endif
}

/* Integrate the continuous states from t0 to t0 + h with inputs held constant, in at most
 * integratorMaxSteps(comp) internal steps (accepted or rejected). */
static fmi2Status integrate(ModelInstance *comp, fmi2Real t0, fmi2Real h) {
    static const double c2 = 1.0 / 5, c3 = 3.0 / 10, c4 = 4.0 / 5, c5 = 8.0 / 9;
    static const double a21 = 1.0 / 5;
    static const double a31 = 3.0 / 40, a32 = 9.0 / 40;
    static const double a41 = 44.0 / 45, a42 = -56.0 / 15, a43 = 32.0 / 9;
    static const double a51 = 19372.0 / 6561, a52 = -25360.0 / 2187, a53 = 64448.0 / 6561,
                        a54 = -212.0 / 729;
    static const double a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247,
                        a64 = 49.0 / 176, a65 = -5103.0 / 18656;
    static const double b1 = 35.0 / 384, b3 = 500.0 / 1113, b4 = 125.0 / 192,
                        b5 = -2187.0 / 6784, b6 = 11.0 / 84;
    static const double e1 = 71.0 / 57600, e3 = -71.0 / 16695, e4 = 71.0 / 1920,
                        e5 = -17253.0 / 339200, e6 = 22.0 / 525, e7 = -1.0 / 40;
    fmi2Real y[NX], yn[NX], s[NX], k1[NX], k2[NX], k3[NX], k4[NX], k5[NX], k6[NX], k7[NX];
    const double tol = integratorTolerance(comp);
    const double tEnd = t0 + h;
    double t = t0;
    double dt = comp->d.lastStepSize > 0 ? comp->d.lastStepSize : h;
    const long maxSteps = integratorMaxSteps(comp);
    long steps = 0;

    for (size_t k = 0; k < NX; k++) y[k] = comp->d.r[modelStateVRs[k]];
    derivativesAt(comp, t, y, k1);

    while (t < tEnd) {
        double err = 0.0, factor;
        int last = 0;
        if (++steps > maxSteps) {
#ifdef VR_INTEGRATOR_MAX_STEPS
            const char *limitName = modelRealVariables[VR_INTEGRATOR_MAX_STEPS].name;
#else
            const char *limitName = "the runtime's limit";
#endif
            logError(comp, "fmi2DoStep: more than %ld internal steps (%s) at t = %.9g, in the "
                           "communication step from t = %.9g to %.9g.",
                     maxSteps, limitName, t, t0, tEnd);
            goto fail;
        }
        double step = dt;
        if (t + step >= tEnd) {
            step = tEnd - t;
            last = 1;
        }
        for (size_t k = 0; k < NX; k++) s[k] = y[k] + step * a21 * k1[k];
        derivativesAt(comp, t + c2 * step, s, k2);
        for (size_t k = 0; k < NX; k++) s[k] = y[k] + step * (a31 * k1[k] + a32 * k2[k]);
        derivativesAt(comp, t + c3 * step, s, k3);
        for (size_t k = 0; k < NX; k++)
            s[k] = y[k] + step * (a41 * k1[k] + a42 * k2[k] + a43 * k3[k]);
        derivativesAt(comp, t + c4 * step, s, k4);
        for (size_t k = 0; k < NX; k++)
            s[k] = y[k] + step * (a51 * k1[k] + a52 * k2[k] + a53 * k3[k] + a54 * k4[k]);
        derivativesAt(comp, t + c5 * step, s, k5);
        for (size_t k = 0; k < NX; k++)
            s[k] = y[k] + step * (a61 * k1[k] + a62 * k2[k] + a63 * k3[k] + a64 * k4[k] +
                                  a65 * k5[k]);
        derivativesAt(comp, t + step, s, k6);
        for (size_t k = 0; k < NX; k++)
            yn[k] = y[k] + step * (b1 * k1[k] + b3 * k3[k] + b4 * k4[k] + b5 * k5[k] +
                                   b6 * k6[k]);
        derivativesAt(comp, t + step, yn, k7);
        for (size_t k = 0; k < NX; k++) {
            double e = step * (e1 * k1[k] + e3 * k3[k] + e4 * k4[k] + e5 * k5[k] + e6 * k6[k] +
                               e7 * k7[k]);
            double sc = tol * (1.0 + fmax(fabs(y[k]), fabs(yn[k])));
            err += (e / sc) * (e / sc);
        }
        err = sqrt(err / NX);
        if (!isfinite(err)) {
            factor = 0.1;
        } else {
            factor = err > 0 ? 0.9 * pow(err, -0.2) : 5.0;
            factor = fmin(5.0, fmax(0.2, factor));
        }
        if (isfinite(err) && err <= 1.0) {
            t = last ? tEnd : t + step;
            memcpy(y, yn, sizeof(y));
            memcpy(k1, k7, sizeof(k1));
            /* a step shortened to hit tEnd must not shrink the next guess */
            dt = step < dt ? fmax(dt, step * factor) : step * factor;
        } else {
            dt = step * factor;
            if (dt < 1e-14 * fmax(1.0, fabs(t))) {
                logError(comp, "fmi2DoStep: step size %g too small at t = %g (non-finite or "
                               "stiff dynamics).", dt, t);
                goto fail;
            }
        }
    }
    comp->d.lastStepSize = dt;
    comp->d.time = tEnd;
    loadStates(comp, y);
    return fmi2OK;

fail:
    comp->d.time = t;
    loadStates(comp, y);
    return fmi2Error;
}
#endif

/* ------------------------------------------------------------------------ */
/* Co-Simulation                                                             */
/* ------------------------------------------------------------------------ */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr, (void)nvr, (void)order, (void)value;
    logError(comp, "fmi2SetRealInputDerivatives: canInterpolateInputs is false.");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    CHECK_INSTANCE(c);
    (void)vr, (void)nvr, (void)order, (void)value;
    logError(comp, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0.");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    CHECK_INSTANCE(c);
    fmi2Status status = fmi2OK;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (badType(comp, "fmi2DoStep", fmi2CoSimulation)) return fmi2Error;
    if (badState(comp, "fmi2DoStep", STATE_STEP_COMPLETE)) return fmi2Error;
    if (!(isfinite(h) && h > 0)) {
        logError(comp, "fmi2DoStep: communication step size %g must be positive and finite.", h);
        return fmi2Error;
    }
    if (!isfinite(t) || fabs(t - comp->d.time) > 1e-9 * fmax(1.0, fabs(comp->d.time))) {
        logError(comp, "fmi2DoStep: communication point %.17g does not match the time of the "
                       "FMU %.17g.", t, comp->d.time);
        return fmi2Error;
    }
    if (!isfinite(t + h) ||
        (comp->stopTimeDefined && t + h > comp->stopTime + 1e-9 * fmax(1.0, fabs(comp->stopTime)))) {
        logError(comp, "fmi2DoStep: the step to %g goes beyond the stop time %g.", t + h,
                 comp->stopTime);
        return fmi2Error;
    }
    updateValues(comp);
#if HAS_DO_STEP
    status = doStep(comp, t, h);
#elif NX > 0
    status = integrate(comp, t, h);
#endif
    if (status <= fmi2Warning) comp->d.time = t + h;
    calculateValues(comp);
    comp->d.valuesDirty = 0;
    if (status > fmi2Warning || !allRealsFinite(comp, "fmi2DoStep")) {
        comp->state = STATE_ERROR;
        return fmi2Error;
    }
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK_INSTANCE(c);
    logError(comp, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending.");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    CHECK_INSTANCE(c);
    (void)s, (void)value;
    logError(comp, "fmi2GetStatus: fmi2DoStep never returns fmi2Pending.");
    return fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_INSTANCE(c);
    if (nullArgument(comp, "fmi2GetRealStatus", "value", value)) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) {
        logError(comp, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available.");
        return fmi2Error;
    }
    *value = comp->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    CHECK_INSTANCE(c);
    (void)s, (void)value;
    logError(comp, "fmi2GetIntegerStatus: no integer status is available.");
    return fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_INSTANCE(c);
    if (nullArgument(comp, "fmi2GetBooleanStatus", "value", value)) return fmi2Error;
    if (s != fmi2Terminated) {
        logError(comp, "fmi2GetBooleanStatus: only fmi2Terminated is available.");
        return fmi2Error;
    }
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    CHECK_INSTANCE(c);
    (void)s, (void)value;
    logError(comp, "fmi2GetStringStatus: no string status is available.");
    return fmi2Error;
}

/* ------------------------------------------------------------------------ */
/* Model Exchange                                                            */
/* ------------------------------------------------------------------------ */

#define CHECK_ME(function)                                                                  \
    if (badType(comp, function, fmi2ModelExchange)) return fmi2Error

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    CHECK_ME("fmi2EnterEventMode");
    if (badState(comp, "fmi2EnterEventMode", STATE_EVENT | STATE_CONTINUOUS_TIME))
        return fmi2Error;
    comp->state = STATE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    CHECK_INSTANCE(c);
    CHECK_ME("fmi2NewDiscreteStates");
    if (badState(comp, "fmi2NewDiscreteStates", STATE_EVENT)) return fmi2Error;
    if (nullArgument(comp, "fmi2NewDiscreteStates", "eventInfo", eventInfo)) return fmi2Error;
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    CHECK_INSTANCE(c);
    CHECK_ME("fmi2EnterContinuousTimeMode");
    if (badState(comp, "fmi2EnterContinuousTimeMode", STATE_EVENT)) return fmi2Error;
    comp->state = STATE_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    CHECK_INSTANCE(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_ME("fmi2CompletedIntegratorStep");
    if (badState(comp, "fmi2CompletedIntegratorStep", STATE_CONTINUOUS_TIME)) return fmi2Error;
    if (nullArgument(comp, "fmi2CompletedIntegratorStep", "enterEventMode", enterEventMode) ||
        nullArgument(comp, "fmi2CompletedIntegratorStep", "terminateSimulation",
                     terminateSimulation))
        return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    CHECK_INSTANCE(c);
    CHECK_ME("fmi2SetTime");
    if (badState(comp, "fmi2SetTime", STATE_EVENT | STATE_CONTINUOUS_TIME)) return fmi2Error;
    if (!isfinite(time)) {
        logError(comp, "fmi2SetTime: refusing non-finite time %g.", time);
        return fmi2Error;
    }
    comp->d.time = time;
    comp->d.valuesDirty = 1;
    return fmi2OK;
}

static int badStateCount(ModelInstance *comp, const char *function, size_t n, size_t expected) {
    if (n == expected) return 0;
    logError(comp, "%s: expected %lu values, got %lu.", function, (unsigned long)expected,
             (unsigned long)n);
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    CHECK_INSTANCE(c);
    CHECK_ME("fmi2SetContinuousStates");
    if (badState(comp, "fmi2SetContinuousStates", STATE_CONTINUOUS_TIME)) return fmi2Error;
    if (badStateCount(comp, "fmi2SetContinuousStates", nx, NX)) return fmi2Error;
    if (nx > 0 && nullArgument(comp, "fmi2SetContinuousStates", "x", x)) return fmi2Error;
    for (size_t k = 0; k < nx; k++) {
        if (!isfinite(x[k])) {
            logError(comp, "fmi2SetContinuousStates: refusing non-finite state %g.", x[k]);
            return fmi2Error;
        }
    }
#if NX > 0
    for (size_t k = 0; k < nx; k++) comp->d.r[modelStateVRs[k]] = x[k];
#endif
    comp->d.valuesDirty = 1;
    return fmi2OK;
}

#define MASK_ME_GET (STATE_INITIALIZATION | STATE_EVENT | STATE_CONTINUOUS_TIME | \
                     STATE_TERMINATED | STATE_ERROR)

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    CHECK_INSTANCE(c);
    CHECK_ME("fmi2GetDerivatives");
    if (badState(comp, "fmi2GetDerivatives", MASK_ME_GET)) return fmi2Error;
    if (badStateCount(comp, "fmi2GetDerivatives", nx, NX)) return fmi2Error;
    if (nx > 0 && nullArgument(comp, "fmi2GetDerivatives", "derivatives", derivatives))
        return fmi2Error;
#if NX > 0
    getDerivatives(comp, derivatives);
    calculateValues(comp);
    comp->d.valuesDirty = 0;
    for (size_t k = 0; k < nx; k++) {
        if (!isfinite(derivatives[k])) {
            logError(comp, "fmi2GetDerivatives: derivative %lu is %g.", (unsigned long)k,
                     derivatives[k]);
            return fmi2Error;
        }
    }
#endif
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    CHECK_INSTANCE(c);
    (void)eventIndicators;
    CHECK_ME("fmi2GetEventIndicators");
    if (badState(comp, "fmi2GetEventIndicators", MASK_ME_GET)) return fmi2Error;
    if (badStateCount(comp, "fmi2GetEventIndicators", ni, 0)) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    CHECK_INSTANCE(c);
    CHECK_ME("fmi2GetContinuousStates");
    if (badState(comp, "fmi2GetContinuousStates", MASK_ME_GET)) return fmi2Error;
    if (badStateCount(comp, "fmi2GetContinuousStates", nx, NX)) return fmi2Error;
    if (nx > 0 && nullArgument(comp, "fmi2GetContinuousStates", "x", x)) return fmi2Error;
#if NX > 0
    for (size_t k = 0; k < nx; k++) x[k] = comp->d.r[modelStateVRs[k]];
#endif
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    CHECK_INSTANCE(c);
    CHECK_ME("fmi2GetNominalsOfContinuousStates");
    if (badState(comp, "fmi2GetNominalsOfContinuousStates", ANY_STATE)) return fmi2Error;
    if (badStateCount(comp, "fmi2GetNominalsOfContinuousStates", nx, NX)) return fmi2Error;
    if (nx > 0 && nullArgument(comp, "fmi2GetNominalsOfContinuousStates", "x_nominal", x_nominal))
        return fmi2Error;
    for (size_t k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}
