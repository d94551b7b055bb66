/*
 * SafetyController: the paper's controllers as a fixed-rate sampled-data FMU.
 *
 * The FMI hooks of fmi_runtime/c/model.h and the timing, the C twin of
 * fmu_controller/component.py (SampledController); controller.h lists the other C files
 * (the control law, the QPs, the margin, the predictor, the deadlock remedy), the math
 * itself is the generated kernel.c. docs/controller-fmu.md gives the timing semantics:
 *   sample instants t_k = t_start + k Ts; a sample is due at the first communication
 *   point t >= t_k - SAMPLE_TOL Ts; at a due point the inputs give u_k (computed in
 *   calculateValues, i.e. direct feedthrough), the outputs show u_{k-d} (0 while k < d);
 *   doStep commits the sample and advances k. The clocked FMI 3 variant
 *   (SafetyControllerClocked, HAS_CLOCK) samples instead when its input clock ticks.
 * With the deadlock remedy on the CLF is taken about a target pose, the goal or a detour
 * waypoint (detour.c): its discrete state is advanced at each due sample (pendingTarget)
 * and committed in doStep (target).
 */
#include <math.h>
#include <string.h>
#include "controller.h"

/* Every constant shared with Python (MODE_*, SAMPLE_TOL, PREDICT_SUBSTEPS, MARGIN_*,
 * FEAS_TOL, the R_*, TURN_MIN, TURN_MAX, MAX_NEST, DWELL and GUARD_* of the deadlock
 * remedy) comes from the generated params.h, the sizes of the state (MAX_DELAY_SAMPLES,
 * MAX_OBSTACLES) from the generated config.h. */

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

/* ---- timing (component.py: SampledController) ---- */

static int sampleDue(ModelInstance *comp)
{
#if HAS_CLOCK /* the clocked FMI 3 variant: a sample is due when its input clock ticked */
    return comp->d.clockTicked;
#else
    const double tk = comp->startTime + comp->d.user.nextSample * R(VR_Ts);
    return comp->d.time >= tk - SAMPLE_TOL * R(VR_Ts);
#endif
}

/* held[] is a ring of the last d + 1 committed samples; heldBack(i) = u_{k-i}. */
void heldBack(ModelInstance *comp, int back, double u[2])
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
#if HAS_CLOCK
    comp->d.clockTicked = 0; /* committed */
#endif
    return entered || marginLost || relaxedNow ? fmi2Warning : fmi2OK;
}
