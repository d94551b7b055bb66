/*
 * A tiny Co-Simulation-only, discrete-time model on the shared runtime
 * (HAS_DO_STEP): at every communication point its outputs are u1 = -k v,
 * u2 = -k omega of the inputs just set (direct feedthrough, as SafetyController
 * at a sample), held over the step; doStep counts the samples.  It exists to test the runtime's custom
 * doStep path and the C host's closed-loop mode; it also shows how a controller
 * FMU is written against fmi_runtime/c/model.h.
 */
#include "model.h"

void setStartValues(ModelInstance *comp) {
    R(VR_k) = 2.0;
    R(VR_v) = 0.0;
    R(VR_omega) = 0.0;
    R(VR_u1) = 0.0;
    R(VR_u2) = 0.0;
    I(VR_samples) = 0;
}

fmi2Status validateParameters(ModelInstance *comp) {
    (void)comp; /* k's range [0, 100] is in the variable table */
    return fmi2OK;
}

void calculateValues(ModelInstance *comp) {
    R(VR_u1) = -R(VR_k) * R(VR_v);
    R(VR_u2) = -R(VR_k) * R(VR_omega);
}

fmi2Status doStep(ModelInstance *comp, fmi2Real t, fmi2Real h) {
    (void)t;
    (void)h;
    I(VR_samples) += 1;
    return fmi2OK;
}
