/*
 * The gamma-m QP with several obstacles and input limits (docs/theory.md, section 6), the C
 * twin of fmu_controller/multi_qp.py. In w = (u_bar1, u_bar2, delta1, delta2):
 *
 *     min 1/2 (|u_bar|^2 + m |delta|^2)
 *     s.t. [L1, L1] w <= b1                                  (CLF, relaxed by delta)
 *          [L2, 0, 0] w <= b2_i,  i = 1 .. n_obstacles       (the CBF rows share L2)
 *          |u_bar1| <= u1_max / rho_r,  |u_bar2| <= u2_max   (the box, where a limit is set)
 *
 * without limits by the closed form of qp.c, with limits by the Goldfarb-Idnani solver
 * qp_solver.c (docs/qp-solver.md).
 */
#include <math.h>
#include <string.h>
#include "controller.h"
#include "qp_solver.h"

/* multi_qp.binding_cbf: min_i b2_i and the CBF bits of the obstacles attaining it. */
static double bindingCbf(const double *b2, int n, int *bits)
{
    double tight = b2[0];
    for (int i = 1; i < n; i++) tight = fmin(tight, b2[i]);
    *bits = 0;
    for (int i = 0; i < n; i++)
        if (b2[i] <= tight + FEAS_TOL * fabs(tight)) *bits |= ACTIVE_CBF_BIT << i;
    return tight;
}

/* multi_qp.cbf_relaxation: the least sigma >= 0 with min over the box of L2 u_bar <=
 * b2 + sigma, plus RELAXATION_MARGIN relative (box[j] < 0: coordinate j has no limit). */
static double cbfRelaxation(const double L2[2], double b2, const double box[2])
{
    double lowest = 0.0;
    for (int j = 0; j < 2; j++) {
        if (box[j] < 0.0) {
            if (L2[j] != 0.0) return 0.0; /* an unlimited coordinate with authority */
        } else {
            lowest -= fabs(L2[j]) * box[j];
        }
    }
    if (lowest <= b2) return 0.0;
    return (lowest - b2) + RELAXATION_MARGIN * (fabs(lowest) + fabs(b2));
}

/* multi_qp.solve_multi: the CBF rows of every obstacle share the normal L2, so their
 * intersection is L2 u_bar <= min_i b2_i. Without limits the closed form (QP1); with
 * limits the box rows join it (qp_solve), the CBF bound raised by cbfRelaxation where the
 * box leaves no room (the documented relaxation). Returns 0 on failure (logged). */
int solveMulti(ModelInstance *comp, const double L1[2], double b1, const double L2[2],
               const double *b2, int nCbf, const double box[2], double ubar[2],
               double delta[2], int *activeSet, int *feasible, double *slack)
{
    double C[QP_MAX_CONSTRAINTS * QP_MAX_VARS], b[QP_MAX_CONSTRAINTS], d[4];
    double w[QP_MAX_VARS], lambda[QP_MAX_CONSTRAINTS];
    int bits[QP_MAX_CONSTRAINTS], active[QP_MAX_CONSTRAINTS], iterations, cbfBits, status;
    int as = 0, m = 0;
    const double tight = bindingCbf(b2, nCbf, &cbfBits);
    if (box[0] < 0.0 && box[1] < 0.0) {
        *feasible = 1;
        *slack = 0.0;
        if (!solveQP(L1, b1, L2, tight, R(VR_m), ubar, delta, &as)) {
            logError(comp, "gamma-m QP infeasible at t = %g.", comp->d.time);
            return 0;
        }
        *activeSet = (as & ~ACTIVE_CBF_BIT) | ((as & ACTIVE_CBF_BIT) ? cbfBits : 0);
        return 1;
    }
    *slack = cbfRelaxation(L2, tight, box);
    *feasible = *slack == 0.0;
    memset(C, 0, sizeof(C));
#define ROW(bound, bit) (b[m] = (bound), bits[m] = (bit), &C[4 * m++])
    {
        double *row = ROW(b1, 1); /* CLF: [L1, L1] w <= b1 (ACTIVE_CLF = 1) */
        row[0] = row[2] = L1[0];
        row[1] = row[3] = L1[1];
        row = ROW(tight + *slack, ACTIVE_CBF_BIT); /* CBF: [L2, 0, 0] w <= min b2 + sigma */
        row[0] = L2[0];
        row[1] = L2[1];
    }
    for (int j = 0; j < 2; j++) {
        if (box[j] < 0.0) continue; /* no limit */
        const int bit = j == 0 ? ACTIVE_LIMIT_U1 : ACTIVE_LIMIT_U2;
        ROW(box[j], bit)[j] = 1.0;
        ROW(box[j], bit)[j] = -1.0;
    }
#undef ROW
    d[0] = d[1] = 1.0;
    d[2] = d[3] = R(VR_m);
    status = qp_solve(4, d, m, C, b, w, lambda, active, &iterations);
    if (status != QP_SOLVED) {
        logError(comp, "gamma-m QP with input limits failed at t = %g (solver status %d).",
                 comp->d.time, status);
        return 0;
    }
    for (int i = 0; i < m; i++)
        if (active[i] && lambda[i] > 0.0) as |= bits[i];
    *activeSet = (as & ~ACTIVE_CBF_BIT) | ((as & ACTIVE_CBF_BIT) ? cbfBits : 0);
    ubar[0] = w[0];
    ubar[1] = w[1];
    delta[0] = w[2];
    delta[1] = w[3];
    return 1;
}
