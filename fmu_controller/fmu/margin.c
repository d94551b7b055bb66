/*
 * The sampled-data margin (the +margin variant; docs/theory.md, section 5), the C twin of
 * controllers.py: Controller.solve_qp_with_margin and the margin of Controller.solve_multi.
 * The CBF row becomes Lf2 B + Lg2 B u_bar <= alpha_B / B_hi - nu_B, with h_lo, B_hi, nu_B
 * bounds over the hold for inputs |u_i| <= U_i (the generated ctl_margin and
 * ctl_obstacle_margin); U starts at |u| of the plain QP and grows by MARGIN_GROWTH until
 * the solution satisfies its own bound (certified), for at most MARGIN_ITERATIONS.
 * Barrier 1 (docs/theory.md, section 8) takes ctl_obstacle_margin_fade for every row and
 * divides each tightened row by its fade, as controllers.py does.
 */
#include <math.h>
#include "controller.h"

/* controllers.py: Controller.solve_qp_with_margin. Returns 1 if certified (then ubar,
 * delta, activeSet and nu hold the tightened solution), 0 to keep the plain one. */
int solveWithMargin(ModelInstance *comp, const double s[5], const double *par,
                    const double *k, double rho_r, const double L1[2], double b1,
                    const double L2[2], double ubar[2], double delta[2], int *activeSet,
                    double *nu)
{
    double U[2], in[CTL_N_MARGIN_INPUTS], mo[CTL_N_MARGIN_OUTPUTS];
    U[0] = fabs(rho_r * ubar[0]);
    U[1] = fabs(ubar[1]);
    for (int it = 0; it < MARGIN_ITERATIONS; it++) {
        double ub[2], dl[2], b2m, u0, u1;
        int as;
        in[CTL_MIN_x] = s[0]; in[CTL_MIN_y] = s[1]; in[CTL_MIN_v] = s[3];
        in[CTL_MIN_omega] = s[4]; in[CTL_MIN_U1] = U[0]; in[CTL_MIN_U2] = U[1];
        in[CTL_MIN_T_hold] = R(VR_Ts);
        ctl_margin(in, par, mo);
        if (!(mo[CTL_MOUT_h_lo] > 0.0)) break;
        b2m = R(VR_alpha_B) / mo[CTL_MOUT_B_hi] - mo[CTL_MOUT_nu_B] - k[CTL_OUT_Lf2_B];
        if (L2[0] == 0.0 && L2[1] == 0.0 && b2m < 0.0) break;
        if (!solveQP(L1, b1, L2, b2m, R(VR_m), ub, dl, &as)) break;
        u0 = fabs(rho_r * ub[0]);
        u1 = fabs(ub[1]);
        if (u0 <= U[0] * (1.0 + MARGIN_CERTIFY_RTOL) && u1 <= U[1] * (1.0 + MARGIN_CERTIFY_RTOL)) {
            ubar[0] = ub[0]; ubar[1] = ub[1]; delta[0] = dl[0]; delta[1] = dl[1];
            *activeSet = as;
            *nu = mo[CTL_MOUT_nu_B];
            return 1;
        }
        U[0] = MARGIN_GROWTH * fmax(U[0], u0);
        U[1] = MARGIN_GROWTH * fmax(U[1], u1);
    }
    return 0;
}

/* Controller.solve_multi with the margin: every CBF row tightened for the hold. */
int solveMultiWithMargin(ModelInstance *comp, const double s[5], const double *par,
                         double rho_r, const double L1[2], double b1,
                         const CbfRow *cbf, int nCbf, const double box[2],
                         double ubar[2], double delta[2], int *activeSet, double *nu)
{
    const double limits[2] = {R(VR_u1_max), R(VR_u2_max)};
    double U[2];
    U[0] = fabs(rho_r * ubar[0]);
    U[1] = fabs(ubar[1]);
    for (int it = 0; it < MARGIN_ITERATIONS; it++) {
        double bounds[MAX_OBSTACLES];
        double ub[2], dl[2], slack, nuMax = 0.0, u0, u1;
        int as, feasible;
        for (int j = 0; j < 2; j++)
            if (limits[j] > 0.0) U[j] = fmin(U[j], limits[j]);
        for (int i = 0; i < nCbf; i++) {
            double in[CTL_N_OBSTACLE_MARGIN_INPUTS], mo[CTL_N_MARGIN_OUTPUTS];
            in[CTL_OMIN_x] = s[0]; in[CTL_OMIN_y] = s[1]; in[CTL_OMIN_v] = s[3];
            in[CTL_OMIN_omega] = s[4]; in[CTL_OMIN_U1] = U[0]; in[CTL_OMIN_U2] = U[1];
            in[CTL_OMIN_T_hold] = R(VR_Ts);
            obstacleCoefficients(comp, i, &in[CTL_OMIN_c0]);
            if (I(VR_barrier) == 1) { /* the faded row, divided by its fade */
                ctl_obstacle_margin_fade(in, par, mo);
                bounds[i] = (R(VR_alpha_B) / mo[CTL_MOUT_B_hi] - mo[CTL_MOUT_nu_B] - cbf[i].Lf2B)
                            / cbf[i].fade;
            } else {
                ctl_obstacle_margin(in, par, mo);
                bounds[i] = R(VR_alpha_B) / mo[CTL_MOUT_B_hi] - mo[CTL_MOUT_nu_B] - cbf[i].Lf2B;
            }
            if (!(mo[CTL_MOUT_h_lo] > 0.0) ||
                (cbf[0].L2[0] == 0.0 && cbf[0].L2[1] == 0.0 && bounds[i] < 0.0))
                return 0;
            nuMax = fmax(nuMax, mo[CTL_MOUT_nu_B]);
        }
        if (!solveMulti(comp, L1, b1, cbf[0].L2, bounds, nCbf, box, ub, dl, &as, &feasible,
                        &slack))
            return 0;
        if (!feasible) return 0;
        u0 = fabs(rho_r * ub[0]);
        u1 = fabs(ub[1]);
        if (u0 <= U[0] * (1.0 + MARGIN_CERTIFY_RTOL) && u1 <= U[1] * (1.0 + MARGIN_CERTIFY_RTOL)) {
            ubar[0] = ub[0]; ubar[1] = ub[1]; delta[0] = dl[0]; delta[1] = dl[1];
            *activeSet = as;
            *nu = nuMax;
            return 1;
        }
        U[0] = MARGIN_GROWTH * fmax(U[0], u0);
        U[1] = MARGIN_GROWTH * fmax(U[1], u1);
    }
    return 0;
}
