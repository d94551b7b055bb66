/*
 * One evaluation of the control law, the C twin of fmu_controller/controllers.py
 * (Controller): the polar coordinates (about the goal or the remedy's
 * target), the generated kernel, the CBF rows of every obstacle, and per mode the nominal
 * law, the pointwise min-norm law or the gamma-m QP (qp.c, multi_qp.c, with the margin of
 * margin.c), then the parking blend and the input limits. model.c calls evaluate at each
 * due sample, with the state predicted over the delay first (predictor.c) if asked.
 */
#include <math.h>
#include <string.h>
#include "controller.h"

static double wrapAngle(double a)
{
    /* to (-pi, pi], as numpy: pi - mod(pi - a, 2 pi) with mod in [0, 2 pi) */
    double r = fmod(M_PI - a, 2.0 * M_PI);
    if (r < 0.0) r += 2.0 * M_PI;
    return M_PI - r;
}

/* n_obstacles is range-checked at the exit of Initialization Mode; before that (a get in
 * Initialization Mode) clamp it so that no table is read out of bounds. */
int nObstacles(ModelInstance *comp)
{
    return I(VR_n_obstacles) < 1 ? 1
         : I(VR_n_obstacles) > MAX_OBSTACLES ? MAX_OBSTACLES : I(VR_n_obstacles);
}

/* controllers.py: parking_weight */
static double parkingWeight(double rho, double rho_min)
{
    return fmin(1.0, fmax(0.0, rho / rho_min - 1.0));
}

/* controllers.Controller.saturate: u clipped to the input limits (where set). */
static void saturate(ModelInstance *comp, double *u1, double *u2)
{
    if (R(VR_u1_max) > 0.0) *u1 = fmin(R(VR_u1_max), fmax(-R(VR_u1_max), *u1));
    if (R(VR_u2_max) > 0.0) *u2 = fmin(R(VR_u2_max), fmax(-R(VR_u2_max), *u2));
}

/* The kernel parameter vector (with P). */
static void kernelParameters(ModelInstance *comp, double par[CTL_N_PARAMETERS])
{
    fillKernelParameters(comp, par);
    par[CTL_PAR_p11] = comp->d.user.P[0];
    par[CTL_PAR_p12] = comp->d.user.P[1];
    par[CTL_PAR_p22] = comp->d.user.P[2];
}

/* The CBF rows of barrier 1 (controllers.py: Controller.fade_terms): every obstacle's
 * faded row divided by its fade, sharing the kinetic normal. */
static int fadeRows(ModelInstance *comp, const double s[5], const double *par, double rho_r,
                    CbfRow *rows)
{
    const int n = nObstacles(comp);
    for (int i = 0; i < n; i++) {
        double in[CTL_N_OBSTACLE_INPUTS], o[CTL_N_OBSTACLE_FADE_OUTPUTS], c[6];
        obstacleCoefficients(comp, i, c);
        in[CTL_OIN_rho] = rho_r; in[CTL_OIN_x] = s[0]; in[CTL_OIN_y] = s[1];
        in[CTL_OIN_theta] = s[2]; in[CTL_OIN_v] = s[3]; in[CTL_OIN_omega] = s[4];
        for (int j = 0; j < 6; j++) in[CTL_OIN_c0 + j] = c[j];
        ctl_obstacle_fade(in, par, o);
        rows[i].h = o[CTL_OFOUT_h];
        rows[i].B = o[CTL_OFOUT_B];
        rows[i].Lf2B = o[CTL_OFOUT_Lf2_B];
        rows[i].fade = o[CTL_OFOUT_fade];
        rows[i].L2[0] = o[CTL_OFOUT_Lg2_E_1];
        rows[i].L2[1] = o[CTL_OFOUT_Lg2_E_2];
        rows[i].b2 = (o[CTL_OFOUT_alpha_B_term] - o[CTL_OFOUT_Lf2_B]) / o[CTL_OFOUT_fade];
    }
    return n;
}

/* The CBF rows of obstacles 1 .. n_obstacles at state s; obstacle 1 from the kernel k. */
static int cbfRows(ModelInstance *comp, const double s[5], const double *par, const double *k,
                   double rho_r, CbfRow *rows)
{
    const int n = nObstacles(comp);
    if (I(VR_barrier) == 1) return fadeRows(comp, s, par, rho_r, rows);
    for (int i = 0; i < n; i++) {
        double in[CTL_N_OBSTACLE_INPUTS], o[CTL_N_OBSTACLE_OUTPUTS], c[6];
        const double *src = k;
        int iH = CTL_OUT_h, iB = CTL_OUT_B, iLf = CTL_OUT_Lf2_B, iL1 = CTL_OUT_Lg2_B_1,
            iL2 = CTL_OUT_Lg2_B_2, iA = CTL_OUT_alpha_B_term;
        if (i > 0) {
            obstacleCoefficients(comp, i, c);
            in[CTL_OIN_rho] = rho_r; in[CTL_OIN_x] = s[0]; in[CTL_OIN_y] = s[1];
            in[CTL_OIN_theta] = s[2]; in[CTL_OIN_v] = s[3]; in[CTL_OIN_omega] = s[4];
            for (int j = 0; j < 6; j++) in[CTL_OIN_c0 + j] = c[j];
            ctl_obstacle(in, par, o);
            src = o;
            iH = CTL_OOUT_h; iB = CTL_OOUT_B; iLf = CTL_OOUT_Lf2_B; iL1 = CTL_OOUT_Lg2_B_1;
            iL2 = CTL_OOUT_Lg2_B_2; iA = CTL_OOUT_alpha_B_term;
        }
        rows[i].h = src[iH];
        rows[i].B = src[iB];
        rows[i].Lf2B = src[iLf];
        rows[i].fade = 1.0;
        rows[i].L2[0] = src[iL1];
        rows[i].L2[1] = src[iL2];
        rows[i].b2 = -(src[iLf] - src[iA]);
    }
    return n;
}

/* The control law at state s = (x, y, theta, v, omega), before the parking blend; the
 * CLF about ``target`` (controllers.py: Controller.kernel). */
static int evaluateLaw(ModelInstance *comp, const double s[5], const DetourTarget *target,
                       Evaluation *e, double *rho_out)
{
    const double x = s[0], y = s[1], theta = s[2], v = s[3], omega = s[4];
    double rho, phi, alpha;
    if (target->detour) { /* polar coordinates of the pose relative to the target */
        double q[3];
        targetFrameState(s, target, q);
        rho = hypot(q[0], q[1]);
        phi = atan2(q[1], q[0]);
        alpha = wrapAngle(q[2] - phi);
    } else {
        rho = hypot(x, y);
        phi = atan2(y, x);
        alpha = wrapAngle(theta - phi);
    }
    const double rho_r = fmax(rho, R(VR_rho_min));
    double in[CTL_N_INPUTS], par[CTL_N_PARAMETERS], k[CTL_N_OUTPUTS];
    in[CTL_IN_rho] = rho_r; in[CTL_IN_phi] = phi; in[CTL_IN_alpha] = alpha;
    in[CTL_IN_x] = x; in[CTL_IN_y] = y; in[CTL_IN_theta] = theta;
    in[CTL_IN_v] = v; in[CTL_IN_omega] = omega;
    kernelParameters(comp, par);
    ctl_kernel(in, par, k);
    *rho_out = rho;

    CbfRow cbf[MAX_OBSTACLES];
    const int nCbf = cbfRows(comp, s, par, k, rho_r, cbf);
    const int limited = R(VR_u1_max) > 0.0 || R(VR_u2_max) > 0.0;
    memset(e, 0, sizeof(*e));
    e->marginOk = 1;
    e->feasible = 1;
    e->h = cbf[0].h;
    e->B = cbf[0].B;
    for (int i = 1; i < nCbf; i++) { /* h = min h_i, B = max B_i */
        e->h = fmin(e->h, cbf[i].h);
        e->B = fmax(e->B, cbf[i].B);
    }
    e->safe = e->h > 0.0;
    if (!e->safe) e->B = 0.0; /* B is undefined outside the safe set */
    e->V = k[CTL_OUT_calV];
    switch (I(VR_mode)) {
    case MODE_NOMINAL:
        e->u1 = k[CTL_OUT_u1_nom];
        e->u2 = k[CTL_OUT_u2_nom];
        return 1;
    case MODE_PMN: { /* controllers.py: pmn_u_bar */
        const double a = k[CTL_OUT_Lf1_calV] + k[CTL_OUT_alpha_clf];
        const double l1 = k[CTL_OUT_Lg1_calV_1], l2 = k[CTL_OUT_Lg1_calV_2];
        const double n2 = l1 * l1 + l2 * l2;
        if (a > 0.0 && n2 != 0.0) {
            e->u1 = rho_r * (-a * l1 / n2);
            e->u2 = -a * l2 / n2;
        }
        return 1;
    }
    default: { /* MODE_QP */
        double L1[2], L2[2], ubar[2], delta[2], b1, b2;
        if (!e->safe) { /* braking fallback (docs/theory.md, section 4) */
            e->u1 = -R(VR_k_z) * v;
            e->u2 = -R(VR_k_omega) * omega;
            return 1;
        }
        L1[0] = k[CTL_OUT_Lg1_calV_1]; L1[1] = k[CTL_OUT_Lg1_calV_2];
        L2[0] = k[CTL_OUT_Lg2_B_1]; L2[1] = k[CTL_OUT_Lg2_B_2];
        b1 = -gammaF(k[CTL_OUT_Lf1_calV] + k[CTL_OUT_alpha_clf], R(VR_gamma));
        b2 = -(k[CTL_OUT_Lf2_B] - k[CTL_OUT_alpha_B_term]);
        if (I(VR_barrier) == 1) { /* the rows' shared normal (theory.md, section 8) */
            L2[0] = cbf[0].L2[0];
            L2[1] = cbf[0].L2[1];
        }
        /* several obstacles, limits or barrier 1 (theory.md, sections 6 and 8) */
        if (nCbf > 1 || limited || I(VR_barrier) == 1) {
            /* box bounds on u_bar from the limits; < 0 means no limit */
            const double box[2] = {R(VR_u1_max) > 0.0 ? R(VR_u1_max) / rho_r : -1.0,
                                   R(VR_u2_max) > 0.0 ? R(VR_u2_max) : -1.0};
            double b2s[MAX_OBSTACLES];
            for (int i = 0; i < nCbf; i++) b2s[i] = cbf[i].b2;
            if (!solveMulti(comp, L1, b1, L2, b2s, nCbf, box, ubar, delta, &e->activeSet,
                            &e->feasible, &e->cbfSlack))
                return 0;
            if (I(VR_margin_mode) == 1)
                e->marginOk = solveMultiWithMargin(comp, s, par, rho_r, L1, b1, cbf, nCbf, box,
                                                   ubar, delta, &e->activeSet, &e->marginNu);
            e->u1 = rho_r * ubar[0];
            e->u2 = ubar[1];
            e->delta1 = delta[0];
            e->delta2 = delta[1];
            return 1;
        }
        if (!solveQP(L1, b1, L2, b2, R(VR_m), ubar, delta, &e->activeSet)) {
            logError(comp, "gamma-m QP infeasible at t = %g (x = %g, y = %g).", comp->d.time, x, y);
            return 0;
        }
        if (I(VR_margin_mode) == 1)
            e->marginOk = solveWithMargin(comp, s, par, k, rho_r, L1, b1, L2, ubar, delta,
                                          &e->activeSet, &e->marginNu);
        e->u1 = rho_r * ubar[0];
        e->u2 = ubar[1];
        e->delta1 = delta[0];
        e->delta2 = delta[1];
        return 1;
    }
    }
}

/* controllers.py: Controller.__call__ at the measured (or predicted) state, with the
 * deadlock remedy's target advanced there first (component.py: SampledController._evaluate):
 * pendingTarget, committed by doStep. */
int evaluate(ModelInstance *comp, Evaluation *e)
{
    ModelUserData *u = &comp->d.user;
    const DetourTarget *target = &u->pendingTarget;
    double rho, w, s[5];
    s[0] = R(VR_x); s[1] = R(VR_y); s[2] = R(VR_theta); s[3] = R(VR_v); s[4] = R(VR_omega);
    if (B(VR_predict_delay) && I(VR_delay_samples) > 0) predictState(comp, s);
    if (I(VR_deadlock_mode) == 1) {
        double par[CTL_N_PARAMETERS];
        kernelParameters(comp, par);
        const double tk = comp->startTime + u->nextSample * R(VR_Ts); /* the sample instant */
        u->pendingTarget = advanceTarget(comp, par, &u->target, s, tk);
    } else {
        u->pendingTarget = u->target;
    }
    if (target->forward) { /* the mirrored unicycle (theta + pi, -v, -u1): same CBF rows */
        s[2] = s[2] + M_PI;
        s[3] = -s[3];
    }
    if (!evaluateLaw(comp, s, target, e, &rho)) return 0;
    w = parkingWeight(rho, R(VR_rho_min));
    e->u1 = w * e->u1 + (1.0 - w) * (-R(VR_k_z) * s[3]);
    e->u2 = w * e->u2 + (1.0 - w) * (-R(VR_k_omega) * s[4]);
    saturate(comp, &e->u1, &e->u2);
    if (target->forward) {
        e->u1 = -e->u1;
        e->delta1 = -e->delta1;
    }
    return 1;
}
