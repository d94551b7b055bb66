/*
 * The delay predictor (predict_delay = true, delay_samples d > 0; docs/theory.md, section 5),
 * the C twin of component.py: predict_state. The measured state is carried over the d
 * inputs still to be applied, u_{k-d} .. u_{k-1}, by the plant model (the unicycle with
 * force inputs): RK4, PREDICT_SUBSTEPS steps per sample period.
 */
#include <math.h>
#include "controller.h"

/* component.py: predict_state -- RK4, PREDICT_SUBSTEPS steps per held input. */
static void plantRhs(const double q[5], const double u[2], double dq[5])
{
    dq[0] = q[3] * cos(q[2]);
    dq[1] = q[3] * sin(q[2]);
    dq[2] = q[4];
    dq[3] = u[0];
    dq[4] = u[1];
}

void predictState(ModelInstance *comp, double s[5])
{
    const int d = I(VR_delay_samples);
    const double h = R(VR_Ts) / PREDICT_SUBSTEPS;
    for (int back = d; back >= 1; back--) { /* u_{k-d} .. u_{k-1}, oldest first */
        double u[2];
        heldBack(comp, back, u);
        for (int n = 0; n < PREDICT_SUBSTEPS; n++) {
            double k1[5], k2[5], k3[5], k4[5], q[5];
            plantRhs(s, u, k1);
            for (int i = 0; i < 5; i++) q[i] = s[i] + h / 2 * k1[i];
            plantRhs(q, u, k2);
            for (int i = 0; i < 5; i++) q[i] = s[i] + h / 2 * k2[i];
            plantRhs(q, u, k3);
            for (int i = 0; i < 5; i++) q[i] = s[i] + h * k3[i];
            plantRhs(q, u, k4);
            for (int i = 0; i < 5; i++)
                s[i] = s[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
        }
    }
}
