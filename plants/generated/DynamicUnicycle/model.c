/* Generated from DynamicUnicycle.mo by plants.c_model -- do not edit. */
#include <math.h>
#include "model.h"

void setStartValues(ModelInstance *comp) {
    R(VR_m) = 10.0;
    R(VR_J) = 0.5;
    R(VR_b_v) = 0.5;
    R(VR_b_w) = 0.05;
    R(VR_T_act) = 0.02;
    R(VR_x0) = 0.0;
    R(VR_y0) = 0.0;
    R(VR_theta0) = 0.0;
    R(VR_v0) = 0.0;
    R(VR_omega0) = 0.0;
    R(VR_F_cmd) = 0.0;
    R(VR_tau_cmd) = 0.0;
    R(VR_F) = 0.0;
    R(VR_tau) = 0.0;
    R(VR_integratorTolerance) = 1e-10;
    R(VR_integratorMaxSteps) = 1000.0;
}

/* the states whose start is an expression of parameters */
void calculateStartValues(ModelInstance *comp) {
    R(VR_x) = R(VR_x0);  /* DynamicUnicycle.mo:15 */
    R(VR_y) = R(VR_y0);  /* DynamicUnicycle.mo:16 */
    R(VR_theta) = R(VR_theta0);  /* DynamicUnicycle.mo:17 */
    R(VR_v) = R(VR_v0);  /* DynamicUnicycle.mo:18 */
    R(VR_omega) = R(VR_omega0);  /* DynamicUnicycle.mo:19 */
}

fmi2Status validateParameters(ModelInstance *comp) {
    (void)comp; /* ranges (min/max) are checked by the runtime */
    return fmi2OK;
}

/* algebraic equations in dependency order, then the state derivatives */
static void evaluate(ModelInstance *comp) {
    R(VR_a) = ((R(VR_F) - (R(VR_b_v) * R(VR_v))) / R(VR_m));  /* DynamicUnicycle.mo:30 */
    R(VR_alpha) = ((R(VR_tau) - (R(VR_b_w) * R(VR_omega))) / R(VR_J));  /* DynamicUnicycle.mo:31 */
    R(VR_der_x) = (R(VR_v) * cos(R(VR_theta)));  /* DynamicUnicycle.mo:25 */
    R(VR_der_y) = (R(VR_v) * sin(R(VR_theta)));  /* DynamicUnicycle.mo:26 */
    R(VR_der_theta) = R(VR_omega);  /* DynamicUnicycle.mo:27 */
    R(VR_der_v) = R(VR_a);  /* DynamicUnicycle.mo:28 */
    R(VR_der_omega) = R(VR_alpha);  /* DynamicUnicycle.mo:29 */
    R(VR_der_F) = ((R(VR_F_cmd) - R(VR_F)) / R(VR_T_act));  /* DynamicUnicycle.mo:32 */
    R(VR_der_tau) = ((R(VR_tau_cmd) - R(VR_tau)) / R(VR_T_act));  /* DynamicUnicycle.mo:33 */
}

void calculateValues(ModelInstance *comp) { evaluate(comp); }

void getDerivatives(ModelInstance *comp, fmi2Real dx[]) {
    evaluate(comp);
    dx[0] = R(VR_der_x);
    dx[1] = R(VR_der_y);
    dx[2] = R(VR_der_theta);
    dx[3] = R(VR_der_v);
    dx[4] = R(VR_der_omega);
    dx[5] = R(VR_der_F);
    dx[6] = R(VR_der_tau);
}
