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
 * With deadlock_mode = 1 the CLF is taken about a target pose, the goal or a detour
 * waypoint (the C twin of fmu_controller/detour.py, below): its discrete state is
 * advanced at each due sample (pendingTarget) and committed in doStep (target).
 */
#include <math.h>
#include <string.h>
#include "model.h"
#include "kernel.h"
#include "params.h"
#include "qp_solver.h"

/* Every constant shared with Python (MODE_*, SAMPLE_TOL, PREDICT_SUBSTEPS, MARGIN_*,
 * FEAS_TOL, the R_*, TURN_MIN, TURN_MAX, MAX_NEST, DWELL and GUARD_* of the deadlock
 * remedy) comes from the generated params.h. */

_Static_assert(sizeof(((DetourTarget *)0)->sides) == MAX_OBSTACLES * sizeof(int),
               "DetourTarget.sides (fmu/__init__.py USER_DATA) must hold MAX_OBSTACLES sides");
_Static_assert(CTL_N_FRAME_INPUTS == 6, "ctl_frame takes the six coefficients c0 .. cyy");

static double wrapAngle(double a)
{
    /* to (-pi, pi], as numpy: pi - mod(pi - a, 2 pi) with mod in [0, 2 pi) */
    double r = fmod(M_PI - a, 2.0 * M_PI);
    if (r < 0.0) r += 2.0 * M_PI;
    return M_PI - r;
}

/* detour.GOAL (the origin, theta = 0, no switch yet), with the sides of ``sides`` (NULL:
 * none chosen). */
static DetourTarget goalTarget(const int *sides)
{
    DetourTarget t;
    memset(&t, 0, sizeof(t));
    t.obstacle = -1;
    t.since = -INFINITY;
    if (sides) memcpy(t.sides, sides, sizeof(t.sides));
    return t;
}

static void resetTargets(ModelInstance *comp)
{
    comp->d.user.target = goalTarget(NULL);
    comp->d.user.pendingTarget = goalTarget(NULL);
}

void setStartValues(ModelInstance *comp)
{
    setParameterStartValues(comp);
    R(VR_x) = 0.0; R(VR_y) = 0.0; R(VR_theta) = 0.0; R(VR_v) = 0.0; R(VR_omega) = 0.0;
    R(VR_u1) = 0.0; R(VR_u2) = 0.0;
    R(VR_h) = 0.0; R(VR_B) = 0.0; R(VR_V) = 0.0; R(VR_delta1) = 0.0; R(VR_delta2) = 0.0;
    R(VR_margin_nu) = 0.0; R(VR_cbf_slack) = 0.0;
    I(VR_active_set) = 0;
    B(VR_safe) = fmi2True;
    B(VR_margin_ok) = fmi2True;
    B(VR_feasible) = fmi2True;
    B(VR_detour) = fmi2False;
    R(VR_target_x) = 0.0; R(VR_target_y) = 0.0;
    memset(&comp->d.user, 0, sizeof(comp->d.user));
    resetTargets(comp);
}

fmi2Status validateParameters(ModelInstance *comp)
{
    if (checkParameterRanges(comp) != fmi2OK) return fmi2Error;
    ctl_lyapunov_P(R(VR_lambda), R(VR_k_rho), R(VR_k_alpha), comp->d.user.P);
    comp->d.user.nextSample = 0;
    comp->d.user.nHeld = 0;
    comp->d.user.wasUnsafe = 0;
    comp->d.user.marginFailed = 0;
    comp->d.user.wasRelaxed = 0;
    comp->d.user.lastFeasible = 1;
    resetTargets(comp);
    return fmi2OK;
}

/* ---- one evaluation of the controller (controllers.py: Controller.__call__) ---- */

typedef struct {
    double u1, u2, h, B, V, delta1, delta2, marginNu, cbfSlack;
    int activeSet, safe, marginOk, feasible;
} Evaluation;

/* One obstacle's CBF row (symbolic.cbf_expressions): L2 u_bar <= b2, and Lf2_B. */
typedef struct {
    double h, B, L2[2], b2, Lf2B;
} CbfRow;

/* qp.py: solve_closed_form. Returns 0 if no active set satisfies the KKT conditions. */
static int feasible(double value, double bound, double scale)
{
    return value <= bound + FEAS_TOL * (fabs(bound) + scale);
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

/* n_obstacles is range-checked at the exit of Initialization Mode; before that (a get in
 * Initialization Mode) clamp it so that no table is read out of bounds. */
static int nObstacles(ModelInstance *comp)
{
    return I(VR_n_obstacles) < 1 ? 1
         : I(VR_n_obstacles) > MAX_OBSTACLES ? MAX_OBSTACLES : I(VR_n_obstacles);
}

/* controllers.py: parking_weight */
static double parkingWeight(double rho, double rho_min)
{
    return fmin(1.0, fmax(0.0, rho / rho_min - 1.0));
}

static int evaluateLaw(ModelInstance *comp, const double s[5], const DetourTarget *target,
                       Evaluation *e, double *rho_out);
static void saturate(ModelInstance *comp, double *u1, double *u2);
static void heldBack(ModelInstance *comp, int back, double u[2]);

/* component.py: predict_state -- RK4, PREDICT_SUBSTEPS steps per held input. */
static void plantRhs(const double q[5], const double u[2], double dq[5])
{
    dq[0] = q[3] * cos(q[2]);
    dq[1] = q[3] * sin(q[2]);
    dq[2] = q[4];
    dq[3] = u[0];
    dq[4] = u[1];
}

static void predictState(ModelInstance *comp, double s[5])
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


/* ---- the deadlock remedy (detour.py: Supervisor) ----
 * Python's min(a, b) is b if b < a else a, max(a, b) is b if b > a else a (a NaN b gives
 * a): pyMin/pyMax keep that, also where fmin/fmax would differ. */

static double pyMin(double a, double b) { return b < a ? b : a; }
static double pyMax(double a, double b) { return b > a ? b : a; }

/* detour.Frame: a keep-out ellipse in its normalized coordinates q = M (p - c). */
typedef struct {
    int index;       /* obstacle index 0 .. n_obstacles - 1 */
    double c[6];     /* coefficients c0 .. cyy */
    double xc, yc, hMin;
    double m[3], mi[3]; /* M = [[m11, m12], [m12, m22]] and M^-1 */
    double rEnter, rLeave; /* this ellipse's thresholds (detour.goal_thresholds) */
} Frame;

typedef struct {
    const double *par; /* the kernel parameter vector */
    Frame frames[MAX_OBSTACLES];
    int n;
} Supervisor;

static void toNormalized(const Frame *f, double x, double y, double q[2])
{
    const double dx = x - f->xc, dy = y - f->yc;
    q[0] = f->m[0] * dx + f->m[1] * dy;
    q[1] = f->m[1] * dx + f->m[2] * dy;
}

static void fromNormalized(const Frame *f, double qx, double qy, double p[2])
{
    p[0] = f->xc + f->mi[0] * qx + f->mi[1] * qy;
    p[1] = f->yc + f->mi[1] * qx + f->mi[2] * qy;
}

/* detour.keep_out_frames: the obstacles with c_xx > 0, det Q > 0 and h_min < 0. */
static void initSupervisor(ModelInstance *comp, const double *par, Supervisor *sv)
{
    const int n = nObstacles(comp);
    sv->par = par;
    sv->n = 0;
    for (int i = 0; i < n; i++) {
        double out[CTL_N_FRAME_OUTPUTS];
        Frame *f = &sv->frames[sv->n];
        obstacleCoefficients(comp, i, f->c);
        ctl_frame(f->c, par, out);
        if (!(f->c[3] > 0.0 && out[CTL_FOUT_det_Q] > 0.0 && out[CTL_FOUT_h_min] < 0.0)) continue;
        f->index = i;
        f->xc = out[CTL_FOUT_xc];
        f->yc = out[CTL_FOUT_yc];
        f->hMin = out[CTL_FOUT_h_min];
        f->m[0] = out[CTL_FOUT_m11]; f->m[1] = out[CTL_FOUT_m12]; f->m[2] = out[CTL_FOUT_m22];
        f->mi[0] = out[CTL_FOUT_i11]; f->mi[1] = out[CTL_FOUT_i12]; f->mi[2] = out[CTL_FOUT_i22];
        {   /* detour.goal_thresholds of the goal's normalized radius */
            double q[2];
            toNormalized(f, 0.0, 0.0, q);
            const double k = pyMin(1.0, LEAVE_SHARE * (hypot(q[0], q[1]) - 1.0) / (R_LEAVE - 1.0));
            f->rEnter = 1.0 + k * (R_ENTER - 1.0);
            f->rLeave = 1.0 + k * (R_LEAVE - 1.0);
        }
        sv->n++;
    }
}

/* The keep-out frame of obstacle ``index``, or NULL. */
static const Frame *frameOf(const Supervisor *sv, int index)
{
    for (int k = 0; k < sv->n; k++)
        if (sv->frames[k].index == index) return &sv->frames[k];
    return NULL;
}

/* detour.segment_clearance: the least normalized radius r of the ellipse along the
 * segment a -> b (returned) and the segment parameter s where it is attained. */
static double segmentClearance(const Supervisor *sv, const Frame *f, const double a[2],
                               const double b[2], double *sOut)
{
    double in[CTL_N_SEGMENT_INPUTS], o[CTL_N_SEGMENT_OUTPUTS];
    in[CTL_SIN_ax] = a[0]; in[CTL_SIN_ay] = a[1]; in[CTL_SIN_bx] = b[0]; in[CTL_SIN_by] = b[1];
    for (int j = 0; j < 6; j++) in[CTL_SIN_c0 + j] = f->c[j];
    ctl_segment(in, sv->par, o);
    const double h0 = o[CTL_SOUT_h0], h1 = o[CTL_SOUT_h1], h2 = o[CTL_SOUT_h2];
    const double s = h2 > 0.0 ? pyMin(1.0, pyMax(0.0, -h1 / (2.0 * h2)))
                              : (h0 <= h0 + h1 + h2 ? 0.0 : 1.0);
    const double h = h0 + h1 * s + h2 * s * s;
    *sOut = s;
    return sqrt(pyMax(0.0, 1.0 - h / f->hMin));
}

/* Supervisor.first_blocker: the first frame (least s) along a -> b, but ``skip``, that it
 * passes within its rEnter, or NULL. */
static const Frame *firstBlocker(const Supervisor *sv, const double a[2], const double b[2],
                                 int skip)
{
    const Frame *first = NULL;
    double firstS = INFINITY;
    for (int k = 0; k < sv->n; k++) {
        const Frame *f = &sv->frames[k];
        double s, r;
        if (f->index == skip) continue;
        r = segmentClearance(sv, f, a, b, &s);
        if (r <= f->rEnter && s < firstS) {
            first = f;
            firstS = s;
        }
    }
    return first;
}

/* Supervisor.guards, GUARD_VISIBLE: max over the frames of rLeave - the clearance of
 * p -> goal (<= 0 where the goal is in view of every ellipse). */
static double visible(const Supervisor *sv, const double p[2])
{
    static const double origin[2] = {0.0, 0.0};
    double out = 0.0, s;
    for (int k = 0; k < sv->n; k++) {
        const Frame *f = &sv->frames[k];
        const double g = f->rLeave - segmentClearance(sv, f, p, origin, &s);
        out = k == 0 ? g : pyMax(out, g);
    }
    return out;
}

/* Supervisor.near_and_blocking: <= 0 where p is near an ellipse (but ``skip``) that
 * blocks the segment p -> aim. */
static double nearAndBlocking(const Supervisor *sv, const double p[2], const double aim[2],
                              int skip)
{
    double out = GUARD_OFF;
    for (int k = 0; k < sv->n; k++) {
        const Frame *f = &sv->frames[k];
        if (f->index != skip) {
            double q[2], s;
            toNormalized(f, p[0], p[1], q);
            const double r = hypot(q[0], q[1]);
            const double c = segmentClearance(sv, f, p, aim, &s);
            out = pyMin(out, pyMax(r - R_NEAR, c - f->rEnter));
        }
    }
    return out;
}

/* Supervisor.guards: the N_GUARDS guard values at position p (fire where <= 0). */
static void guards(const Supervisor *sv, const DetourTarget *t, const double p[2],
                   double g[N_GUARDS])
{
    static const double origin[2] = {0.0, 0.0};
    const Frame *f;
    for (int k = 0; k < N_GUARDS; k++) g[k] = GUARD_OFF;
    if (sv->n == 0) return;
    if (!t->detour) {
        g[GUARD_BLOCKED] = nearAndBlocking(sv, p, origin, -1);
        return;
    }
    g[GUARD_VISIBLE] = visible(sv, p);
    f = frameOf(sv, t->obstacle);
    if (f) {
        double q[2], w[2];
        toNormalized(f, p[0], p[1], q);
        toNormalized(f, t->x, t->y, w);
        g[GUARD_ARRIVED] = hypot(q[0] - w[0], q[1] - w[1]) - R_ARRIVE;
    } else { /* no such keep-out ellipse (not a state of this FMU): plan again */
        g[GUARD_ARRIVED] = -GUARD_OFF;
    }
    {
        const double aim[2] = {t->x, t->y};
        g[GUARD_WAY_BLOCKED] = nearAndBlocking(sv, p, aim, t->obstacle);
    }
}

/* Supervisor.side: +1 (counterclockwise) or -1. */
static int side(const Frame *f, const double p[2], const double aim[2])
{
    double a[2], b[2];
    toNormalized(f, p[0], p[1], a);
    toNormalized(f, aim[0], aim[1], b);
    const double cross = (b[0] - a[0]) * -a[1] - (b[1] - a[1]) * -a[0]; /* d x (center - a) */
    return cross >= 0.0 ? 1 : -1;
}

/* Supervisor.waypoint: the waypoint (real coordinates) on the way from p around f
 * towards aim. A radius 0 (p or aim at the center) gives R_WAYPOINT / 0 = inf, hence
 * acos(1) = 0, as Python's max(radius, 1e-300) for aim. */
static void waypoint(const Frame *f, const double p[2], const double aim[2], int sd,
                     double w[2])
{
    double a[2], b[2];
    toNormalized(f, p[0], p[1], a);
    toNormalized(f, aim[0], aim[1], b);
    const double psiA = atan2(a[1], a[0]) + sd * acos(pyMin(1.0, R_WAYPOINT / hypot(a[0], a[1])));
    const double psiB = atan2(b[1], b[0]) - sd * acos(pyMin(1.0, R_WAYPOINT / hypot(b[0], b[1])));
    double arc = fmod(sd * (psiB - psiA), 2.0 * M_PI);
    arc = arc < 0.0 ? arc + 2.0 * M_PI : arc;
    const double half = pyMin(pyMax(arc / 2.0, TURN_MIN), TURN_MAX);
    const double psi = psiA + sd * half, r = R_WAYPOINT / cos(half);
    fromNormalized(f, r * cos(psi), r * sin(psi), w);
}

/* Supervisor.plan: the target from ``state`` (x, y, theta) with the sides ``sides``. */
static DetourTarget plan(const Supervisor *sv, const int *sides, const double state[3])
{
    DetourTarget t = goalTarget(sides);
    const double p[2] = {state[0], state[1]};
    double aim[2] = {0.0, 0.0};
    const Frame *frame = NULL;
    for (int n = 0; n < MAX_NEST; n++) {
        const Frame *blocker = firstBlocker(sv, p, aim, frame == NULL ? -1 : frame->index);
        double w[2];
        if (blocker == NULL) break;
        frame = blocker;
        if (t.sides[frame->index] == 0) t.sides[frame->index] = side(frame, p, aim);
        waypoint(frame, p, aim, t.sides[frame->index], w);
        aim[0] = w[0];
        aim[1] = w[1];
    }
    if (frame == NULL) return t; /* the goal */
    t.detour = 1;
    t.x = aim[0];
    t.y = aim[1];
    t.theta = atan2(p[1] - aim[1], p[0] - aim[0]); /* the target frame faces the robot */
    t.forward = cos(state[2] - (t.theta + M_PI)) > 0.0; /* heading to the aim */
    t.obstacle = frame->index;
    return t;
}

/* Supervisor.transition */
static DetourTarget transition(const Supervisor *sv, const DetourTarget *t, const double state[3],
                               int guard)
{
    if (guard == GUARD_VISIBLE) return goalTarget(t->sides);
    return plan(sv, t->sides, state);
}

/* Supervisor.advance: the target at time t and ``state``: the transition of the first
 * guard that holds, once DWELL has passed since the last switch, else ``target``. */
static DetourTarget advance(const Supervisor *sv, const DetourTarget *target,
                            const double state[3], double t)
{
    double g[N_GUARDS];
    DetourTarget next;
    int fired = -1;
    if (t < target->since + DWELL) return *target;
    guards(sv, target, state, g);
    for (int k = 0; k < N_GUARDS && fired < 0; k++)
        if (g[k] <= 0.0) fired = k;
    if (fired < 0) return *target;
    next = transition(sv, target, state, fired);
    next.since = t;
    return next;
}

/* detour.target_frame_state: the pose of s relative to the target pose. */
static void targetFrameState(const double s[5], const DetourTarget *t, double out[3])
{
    const double c = cos(t->theta), sn = sin(t->theta);
    const double dx = s[0] - t->x, dy = s[1] - t->y;
    out[0] = c * dx + sn * dy;
    out[1] = -sn * dx + c * dy;
    out[2] = s[2] - t->theta;
}

/* The kernel parameter vector (with P). */
static void kernelParameters(ModelInstance *comp, double par[CTL_N_PARAMETERS])
{
    fillKernelParameters(comp, par);
    par[CTL_PAR_p11] = comp->d.user.P[0];
    par[CTL_PAR_p12] = comp->d.user.P[1];
    par[CTL_PAR_p22] = comp->d.user.P[2];
}

/* controllers.py: Controller.__call__ at the measured (or predicted) state, with the
 * deadlock remedy's target advanced there first (component.py: SampledController._evaluate):
 * pendingTarget, committed by doStep. */
static int evaluate(ModelInstance *comp, Evaluation *e)
{
    ModelUserData *u = &comp->d.user;
    const DetourTarget *target = &u->pendingTarget;
    double rho, w, s[5];
    s[0] = R(VR_x); s[1] = R(VR_y); s[2] = R(VR_theta); s[3] = R(VR_v); s[4] = R(VR_omega);
    if (B(VR_predict_delay) && I(VR_delay_samples) > 0) predictState(comp, s);
    if (I(VR_deadlock_mode) == 1) {
        double par[CTL_N_PARAMETERS];
        Supervisor sv;
        kernelParameters(comp, par);
        initSupervisor(comp, par, &sv);
        const double tk = comp->startTime + u->nextSample * R(VR_Ts); /* the sample instant */
        u->pendingTarget = advance(&sv, &u->target, s, tk);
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

/* controllers.py: Controller.solve_qp_with_margin. Returns 1 if certified (then ubar,
 * delta, activeSet and nu hold the tightened solution), 0 to keep the plain one. */
static int solveWithMargin(ModelInstance *comp, const double s[5], const double *par,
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
static int solveMulti(ModelInstance *comp, const double L1[2], double b1, const double L2[2],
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

/* The CBF rows of obstacles 1 .. n_obstacles at state s; obstacle 1 from the kernel k. */
static int cbfRows(ModelInstance *comp, const double s[5], const double *par, const double *k,
                   double rho_r, CbfRow *rows)
{
    const int n = nObstacles(comp);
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
        rows[i].L2[0] = src[iL1];
        rows[i].L2[1] = src[iL2];
        rows[i].b2 = -(src[iLf] - src[iA]);
    }
    return n;
}

/* Controller.solve_multi with the margin: every CBF row tightened for the hold. */
static int solveMultiWithMargin(ModelInstance *comp, const double s[5], const double *par,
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
            ctl_obstacle_margin(in, par, mo);
            bounds[i] = R(VR_alpha_B) / mo[CTL_MOUT_B_hi] - mo[CTL_MOUT_nu_B] - cbf[i].Lf2B;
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

/* controllers.Controller.saturate: u clipped to the input limits (where set). */
static void saturate(ModelInstance *comp, double *u1, double *u2)
{
    if (R(VR_u1_max) > 0.0) *u1 = fmin(R(VR_u1_max), fmax(-R(VR_u1_max), *u1));
    if (R(VR_u2_max) > 0.0) *u2 = fmin(R(VR_u2_max), fmax(-R(VR_u2_max), *u2));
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
        if (nCbf > 1 || limited) { /* several obstacles and/or limits (theory.md, sec. 6) */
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
        R(VR_delta1) = e.delta1; R(VR_delta2) = e.delta2; R(VR_margin_nu) = e.marginNu;
        R(VR_cbf_slack) = e.cbfSlack;
        I(VR_active_set) = e.activeSet;
        B(VR_safe) = e.safe ? fmi2True : fmi2False;
        B(VR_margin_ok) = e.marginOk ? fmi2True : fmi2False;
        B(VR_feasible) = e.feasible ? fmi2True : fmi2False;
        B(VR_detour) = s->pendingTarget.detour ? fmi2True : fmi2False;
        R(VR_target_x) = s->pendingTarget.x;
        R(VR_target_y) = s->pendingTarget.y;
    } else {
        s->pendingValid = 0;
        R(VR_h) = s->last[0]; R(VR_B) = s->last[1]; R(VR_V) = s->last[2];
        R(VR_delta1) = s->last[3]; R(VR_delta2) = s->last[4]; R(VR_margin_nu) = s->last[5];
        R(VR_cbf_slack) = s->last[6];
        I(VR_active_set) = s->lastActiveSet;
        B(VR_safe) = s->lastSafe ? fmi2True : fmi2False;
        B(VR_margin_ok) = s->lastMarginOk ? fmi2True : fmi2False;
        B(VR_feasible) = s->lastFeasible ? fmi2True : fmi2False;
        B(VR_detour) = s->target.detour ? fmi2True : fmi2False; /* the last sample's */
        R(VR_target_x) = s->target.x;
        R(VR_target_y) = s->target.y;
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
    s->last[3] = R(VR_delta1); s->last[4] = R(VR_delta2); s->last[5] = R(VR_margin_nu);
    s->last[6] = R(VR_cbf_slack);
    s->lastActiveSet = I(VR_active_set);
    s->lastSafe = B(VR_safe) == fmi2True;
    s->lastMarginOk = B(VR_margin_ok) == fmi2True;
    s->lastFeasible = B(VR_feasible) == fmi2True;
    s->target = s->pendingTarget;
    const int relaxedNow = !s->lastFeasible && !s->wasRelaxed;
    if (relaxedNow)
        logWarning(comp, "t = %g: the CBF constraints and the input limits cannot all hold; "
                         "relaxing every CBF row by the slack %g (docs/theory.md, section 6).",
                   comp->d.time, R(VR_cbf_slack));
    s->wasRelaxed = !s->lastFeasible;
    const int marginLost = !s->lastMarginOk && !s->marginFailed;
    if (marginLost)
        logWarning(comp, "t = %g: the sampled-data margin cannot be met (h may reach 0 within "
                         "the hold, or no certified input bound); applying the plain QP.",
                   comp->d.time);
    s->marginFailed = !s->lastMarginOk;
    const int entered = !s->lastSafe && !s->wasUnsafe;
    if (entered)
        logWarning(comp, "t = %g: measured state outside the safe set (h = %g <= 0); "
                         "B is undefined, %s.", comp->d.time, R(VR_h),
                   I(VR_mode) == MODE_QP ? "applying the braking fallback u = (-k_z v, -k_omega omega)"
                                         : "the control law ignores B");
    s->wasUnsafe = !s->lastSafe;
    s->nextSample++;
    return entered || marginLost || relaxedNow ? fmi2Warning : fmi2OK;
}
