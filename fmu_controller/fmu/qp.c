/*
 * The gamma-m QP (eq. QP1) of one obstacle in closed form, the C twin of fmu_controller/qp.py:
 *
 *     min 1/2 (|u_bar|^2 + m |delta|^2)  s.t.  L1 (u_bar + delta) <= b1  (CLF),
 *                                              L2 u_bar <= b2            (CBF),
 *
 * by enumerating the four active sets of the KKT conditions (docs/theory.md).
 */
#include <math.h>
#include "controller.h"

/* qp._feasible: value <= bound up to rounding (scale bounds the terms of value). */
static int feasible(double value, double bound, double scale)
{
    return value <= bound + FEAS_TOL * (fabs(bound) + scale);
}

/* qp.py: solve_closed_form. Returns 0 if no active set satisfies the KKT conditions. */
int solveQP(const double L1[2], double b1, const double L2[2], double b2, double m,
            double ubar[2], double delta[2], int *activeSet)
{
    const double g11 = (1.0 + 1.0 / m) * (L1[0] * L1[0] + L1[1] * L1[1]);
    const double g12 = L1[0] * L2[0] + L1[1] * L2[1];
    const double g22 = L2[0] * L2[0] + L2[1] * L2[1];
    const double n1 = sqrt(g11), n2 = sqrt(g22);
    const double det = g11 * g22 - g12 * g12;
    double lam1 = 0.0, lam2 = 0.0;
    if (feasible(0.0, b1, 0.0) && feasible(0.0, b2, 0.0)) {
        *activeSet = 0;
    } else if (g11 > 0.0 && -b1 / g11 >= 0.0 && feasible(b1 / g11 * g12, b2, -b1 / g11 * n1 * n2)) {
        lam1 = -b1 / g11;
        *activeSet = 1;
    } else if (g22 > 0.0 && -b2 / g22 >= 0.0 && feasible(b2 / g22 * g12, b1, -b2 / g22 * n1 * n2)) {
        lam2 = -b2 / g22;
        *activeSet = 2;
    } else if (det > 0.0 && (-b1 * g22 + b2 * g12) / det >= 0.0 &&
               (-b2 * g11 + b1 * g12) / det >= 0.0) {
        lam1 = (-b1 * g22 + b2 * g12) / det;
        lam2 = (-b2 * g11 + b1 * g12) / det;
        *activeSet = 3;
    } else {
        return 0;
    }
    ubar[0] = -(lam1 * L1[0] + lam2 * L2[0]);
    ubar[1] = -(lam1 * L1[1] + lam2 * L2[1]);
    delta[0] = -(lam1 / m) * L1[0];
    delta[1] = -(lam1 / m) * L1[1];
    return 1;
}

/* qp.py: gamma_f */
double gammaF(double s, double gamma) { return s >= 0.0 ? gamma * s : s; }
