/*
 * The deadlock remedy (the +detour variant; docs/theory.md, section 7), the C twin of
 * fmu_controller/detour.py: the supervisor of the hybrid target (the goal or a detour
 * waypoint beside a keep-out ellipse), its guards, plan and transitions. The geometry
 * (normalized coordinates, h along a segment) is the generated ctl_frame and ctl_segment.
 * controllers.c advances the target at each due sample (pendingTarget), model.c commits
 * it in doStep (target).
 *
 * Python's min(a, b) is b if b < a else a, max(a, b) is b if b > a else a (a NaN b gives
 * a): pyMin/pyMax keep that, also where fmin/fmax would differ.
 */
#include <math.h>
#include <string.h>
#include "controller.h"

_Static_assert(CTL_N_FRAME_INPUTS == 6, "ctl_frame takes the six coefficients c0 .. cyy");

static double pyMin(double a, double b) { return b < a ? b : a; }
static double pyMax(double a, double b) { return b > a ? b : a; }

/* detour.GOAL (the origin, theta = 0, no switch yet), with the sides of ``sides`` (NULL:
 * none chosen). */
DetourTarget goalTarget(const int *sides)
{
    DetourTarget t;
    memset(&t, 0, sizeof(t));
    t.obstacle = -1;
    t.since = -INFINITY;
    if (sides) memcpy(t.sides, sides, sizeof(t.sides));
    return t;
}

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

/* Supervisor.advance over the keep-out ellipses of the FMU's obstacles. */
DetourTarget advanceTarget(ModelInstance *comp, const double *par, const DetourTarget *target,
                           const double state[3], double t)
{
    Supervisor sv;
    initSupervisor(comp, par, &sv);
    return advance(&sv, target, state, t);
}

/* detour.target_frame_state: the pose of s relative to the target pose. */
void targetFrameState(const double s[5], const DetourTarget *t, double out[3])
{
    const double c = cos(t->theta), sn = sin(t->theta);
    const double dx = s[0] - t->x, dy = s[1] - t->y;
    out[0] = c * dx + sn * dy;
    out[1] = -sn * dx + c * dy;
    out[2] = s[2] - t->theta;
}
