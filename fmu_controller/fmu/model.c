/*
 * SafetyController: the paper's controllers as a fixed-rate sampled-data FMU.
 *
 * The C twin of fmu_controller/component.py (timing) and fmu_controller/controllers.py
 * + qp.py (modes, QP closed form); the math itself is the generated kernel.c.
 * docs/controller-fmu.md gives the timing semantics:
 *   sample instants t_k = t_start + k Ts; a sample is due at the first communication
 *   point t >= t_k - SAMPLE_TOL Ts; at a due point the inputs give u_k (computed in
 *   calculateValues, i.e. direct feedthrough), the outputs show u_{k-d} (0 while k < d);
 *   doStep commits the sample and advances k.
 */
#include <math.h>
#include <string.h>
#include "model.h"
#include "kernel.h"
#include "params.h"

#define SAMPLE_TOL 1e-6
#define MODE_NOMINAL 0
#define MODE_PMN 1
#define MODE_QP 2

static double wrapAngle(double a)
{
    /* to (-pi, pi], as numpy: pi - mod(pi - a, 2 pi) with mod in [0, 2 pi) */
    double r = fmod(M_PI - a, 2.0 * M_PI);
    if (r < 0.0) r += 2.0 * M_PI;
    return M_PI - r;
}

void setStartValues(ModelInstance *comp)
{
    setParameterStartValues(comp);
    R(VR_x) = 0.0; R(VR_y) = 0.0; R(VR_theta) = 0.0; R(VR_v) = 0.0; R(VR_omega) = 0.0;
    R(VR_u1) = 0.0; R(VR_u2) = 0.0;
    R(VR_h) = 0.0; R(VR_B) = 0.0; R(VR_V) = 0.0; R(VR_delta1) = 0.0; R(VR_delta2) = 0.0;
    I(VR_active_set) = 0;
    B(VR_safe) = fmi2True;
    memset(&comp->d.user, 0, sizeof(comp->d.user));
}

fmi2Status validateParameters(ModelInstance *comp)
{
    if (checkParameterRanges(comp) != fmi2OK) return fmi2Error;
    ctl_lyapunov_P(R(VR_lambda), R(VR_k_rho), R(VR_k_alpha), comp->d.user.P);
    comp->d.user.nextSample = 0;
    comp->d.user.nHeld = 0;
    comp->d.user.wasUnsafe = 0;
    return fmi2OK;
}

/* ---- one evaluation of the controller (controllers.py: Controller.__call__) ---- */

typedef struct {
    double u1, u2, h, B, V, delta1, delta2;
    int activeSet, safe;
} Evaluation;

/* qp.py: solve_closed_form. Returns 0 if no active set satisfies the KKT conditions. */
static int feasible(double value, double bound, double scale)
{
    return value <= bound + 1e-12 * (fabs(bound) + scale);
}

static int solveQP(const double L1[2], double b1, const double L2[2], double b2, double m,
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

static double gammaF(double s, double gamma) { return s >= 0.0 ? gamma * s : s; }

/* controllers.py: parking_weight */
static double parkingWeight(double rho, double rho_min)
{
    return fmin(1.0, fmax(0.0, rho / rho_min - 1.0));
}

static int evaluateLaw(ModelInstance *comp, Evaluation *e, double *rho_out);

static int evaluate(ModelInstance *comp, Evaluation *e)
{
    double rho, w;
    if (!evaluateLaw(comp, e, &rho)) return 0;
    w = parkingWeight(rho, R(VR_rho_min));
    e->u1 = w * e->u1 + (1.0 - w) * (-R(VR_k_z) * R(VR_v));
    e->u2 = w * e->u2 + (1.0 - w) * (-R(VR_k_omega) * R(VR_omega));
    return 1;
}

static int evaluateLaw(ModelInstance *comp, Evaluation *e, double *rho_out)
{
    const double x = R(VR_x), y = R(VR_y), theta = R(VR_theta), v = R(VR_v), omega = R(VR_omega);
    const double rho = hypot(x, y), phi = atan2(y, x);
    const double rho_r = fmax(rho, R(VR_rho_min));
    double in[CTL_N_INPUTS], par[CTL_N_PARAMETERS], k[CTL_N_OUTPUTS];
    in[CTL_IN_rho] = rho_r; in[CTL_IN_phi] = phi; in[CTL_IN_alpha] = wrapAngle(theta - phi);
    in[CTL_IN_x] = x; in[CTL_IN_y] = y; in[CTL_IN_theta] = theta;
    in[CTL_IN_v] = v; in[CTL_IN_omega] = omega;
    fillKernelParameters(comp, par);
    par[CTL_PAR_p11] = comp->d.user.P[0];
    par[CTL_PAR_p12] = comp->d.user.P[1];
    par[CTL_PAR_p22] = comp->d.user.P[2];
    ctl_kernel(in, par, k);
    *rho_out = rho;

    memset(e, 0, sizeof(*e));
    e->h = k[CTL_OUT_h];
    e->safe = e->h > 0.0;
    e->B = e->safe ? k[CTL_OUT_B] : 0.0; /* B is undefined outside the safe set */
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
        if (!solveQP(L1, b1, L2, b2, R(VR_m), ubar, delta, &e->activeSet)) {
            logError(comp, "gamma-m QP infeasible at t = %g (x = %g, y = %g).", comp->d.time, x, y);
            return 0;
        }
        e->u1 = rho_r * ubar[0];
        e->u2 = ubar[1];
        e->delta1 = delta[0];
        e->delta2 = delta[1];
        return 1;
    }
    }
}

/* ---- timing (component.py: SampledController) ---- */

static int sampleDue(ModelInstance *comp)
{
    const double tk = comp->startTime + comp->d.user.nextSample * R(VR_Ts);
    return comp->d.time >= tk - SAMPLE_TOL * R(VR_Ts);
}

/* held[] is a ring of the last d + 1 committed samples; heldBack(i) = u_{k-i}. */
static void heldBack(ModelInstance *comp, int back, double u[2])
{
    ModelUserData *s = &comp->d.user;
    const int size = I(VR_delay_samples) + 1;
    if (back > s->nHeld || back < 1) {
        u[0] = u[1] = 0.0;
        return;
    }
    const int idx = ((s->newest - (back - 1)) % size + size) % size;
    u[0] = s->held[2 * idx];
    u[1] = s->held[2 * idx + 1];
}

void calculateValues(ModelInstance *comp)
{
    ModelUserData *s = &comp->d.user;
    const int due = sampleDue(comp);
    const int back = I(VR_delay_samples) + (due ? 0 : 1);
    Evaluation e;
    if (due) {
        if (!evaluate(comp, &e)) {
            s->pendingValid = 0;
            R(VR_u1) = R(VR_u2) = NAN; /* caught by the runtime: error state */
            return;
        }
        s->pending[0] = e.u1;
        s->pending[1] = e.u2;
        s->pendingValid = 1;
        R(VR_h) = e.h; R(VR_B) = e.B; R(VR_V) = e.V;
        R(VR_delta1) = e.delta1; R(VR_delta2) = e.delta2;
        I(VR_active_set) = e.activeSet;
        B(VR_safe) = e.safe ? fmi2True : fmi2False;
    } else {
        s->pendingValid = 0;
        R(VR_h) = s->last[0]; R(VR_B) = s->last[1]; R(VR_V) = s->last[2];
        R(VR_delta1) = s->last[3]; R(VR_delta2) = s->last[4];
        I(VR_active_set) = s->lastActiveSet;
        B(VR_safe) = s->lastSafe ? fmi2True : fmi2False;
    }
    if (back == 0) {
        R(VR_u1) = s->pending[0];
        R(VR_u2) = s->pending[1];
    } else {
        double u[2];
        heldBack(comp, back, u);
        R(VR_u1) = u[0];
        R(VR_u2) = u[1];
    }
}

fmi2Status doStep(ModelInstance *comp, fmi2Real t, fmi2Real h)
{
    ModelUserData *s = &comp->d.user;
    (void)t;
    if (h > R(VR_Ts) * (1.0 + SAMPLE_TOL)) {
        logError(comp, "fmi2DoStep: communication step %g s exceeds the sample period Ts = %g s.",
                 h, R(VR_Ts));
        return fmi2Error;
    }
    if (!sampleDue(comp)) return fmi2OK;
    if (!s->pendingValid) return fmi2Error; /* evaluation failed; logged */
    {
        const int size = I(VR_delay_samples) + 1;
        s->newest = (s->newest + 1) % size;
        s->held[2 * s->newest] = s->pending[0];
        s->held[2 * s->newest + 1] = s->pending[1];
        if (s->nHeld < size) s->nHeld++;
    }
    s->last[0] = R(VR_h); s->last[1] = R(VR_B); s->last[2] = R(VR_V);
    s->last[3] = R(VR_delta1); s->last[4] = R(VR_delta2);
    s->lastActiveSet = I(VR_active_set);
    s->lastSafe = B(VR_safe) == fmi2True;
    const int entered = !s->lastSafe && !s->wasUnsafe;
    if (entered)
        logWarning(comp, "t = %g: measured state outside the safe set (h = %g <= 0); "
                         "B is undefined, %s.", comp->d.time, R(VR_h),
                   I(VR_mode) == MODE_QP ? "applying the braking fallback u = (-k_z v, -k_omega omega)"
                                         : "the control law ignores B");
    s->wasUnsafe = !s->lastSafe;
    s->nextSample++;
    return entered ? fmi2Warning : fmi2OK;
}
