/* Generated from ForceUnicycle.mo by plants.c_model -- do not edit. */
#include <math.h>
#include "model.h"

void setStartValues(ModelInstance *comp) {
    R(VR_x0) = 0.0;
    R(VR_y0) = 0.0;
    R(VR_theta0) = 0.0;
    R(VR_v0) = 0.0;
    R(VR_omega0) = 0.0;
    R(VR_u1) = 0.0;
    R(VR_u2) = 0.0;
    R(VR_integratorTolerance) = 1e-10;
    R(VR_integratorMaxSteps) = 1000.0;
}

/* the states whose start is an expression of parameters */
void calculateStartValues(ModelInstance *comp) {
    R(VR_x) = R(VR_x0);  /* ForceUnicycle.mo:10 */
    R(VR_y) = R(VR_y0);  /* ForceUnicycle.mo:11 */
    R(VR_theta) = R(VR_theta0);  /* ForceUnicycle.mo:12 */
    R(VR_v) = R(VR_v0);  /* ForceUnicycle.mo:13 */
    R(VR_omega) = R(VR_omega0);  /* ForceUnicycle.mo:14 */
}

fmi2Status validateParameters(ModelInstance *comp) {
    (void)comp; /* ranges (min/max) are checked by the runtime */
    return fmi2OK;
}

/* algebraic equations in dependency order, then the state derivatives */
static void evaluate(ModelInstance *comp) {
    R(VR_der_x) = (R(VR_v) * cos(R(VR_theta)));  /* ForceUnicycle.mo:16 */
    R(VR_der_y) = (R(VR_v) * sin(R(VR_theta)));  /* ForceUnicycle.mo:17 */
    R(VR_der_theta) = R(VR_omega);  /* ForceUnicycle.mo:18 */
    R(VR_der_v) = R(VR_u1);  /* ForceUnicycle.mo:19 */
    R(VR_der_omega) = R(VR_u2);  /* ForceUnicycle.mo:20 */
}

void calculateValues(ModelInstance *comp) { evaluate(comp); }

void getDerivatives(ModelInstance *comp, fmi2Real dx[]) {
    evaluate(comp);
    dx[0] = R(VR_der_x);
    dx[1] = R(VR_der_y);
    dx[2] = R(VR_der_theta);
    dx[3] = R(VR_der_v);
    dx[4] = R(VR_der_omega);
}
