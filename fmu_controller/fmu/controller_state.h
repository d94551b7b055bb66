/*
 * controller_state.h -- the controller FMU's discrete state, ModelUserData (fmi_runtime/c/model.h:
 * plain data, no pointers; fmi2GetFMUstate copies it with the rest of ModelData).
 *
 * Included by the generated config.h (its extra_config, fmu_controller/fmu/params_c.py:
 * state_config), after the two sizes it needs, both from fmu_controller/params.py:
 * MAX_DELAY_SAMPLES (the ring of held inputs) and MAX_OBSTACLES (the sides of the detour).
 * The functions of the C files share controller.h, which includes this through model.h.
 */
#ifndef CTL_CONTROLLER_STATE_H
#define CTL_CONTROLLER_STATE_H

#if !defined(MAX_DELAY_SAMPLES) || !defined(MAX_OBSTACLES)
#error "config.h defines MAX_DELAY_SAMPLES and MAX_OBSTACLES before including controller_state.h"
#endif

/* The discrete state of the deadlock remedy (fmu_controller.detour.Target). */
typedef struct {
    int detour;               /* 1: a waypoint, 0: the goal (the origin, theta = 0) */
    int forward;              /* the waypoint is approached driving forwards (mirrored) */
    int obstacle;             /* index of the keep-out ellipse gone around, -1 none */
    double x, y, theta;       /* the target pose */
    double since;             /* time of the last switch (-inf: none yet) */
    int sides[MAX_OBSTACLES]; /* side each obstacle is passed on: +1, -1, 0 not chosen */
} DetourTarget;

/* The timing state of the sampled-data component (component.py: _ComponentState). */
typedef struct {
    double P[3];              /* Lyapunov matrix (p11, p12, p22) */
    int nextSample;           /* index k of the next sample instant */
    int newest, nHeld;        /* ring of the last d + 1 committed samples */
    double held[2 * (MAX_DELAY_SAMPLES + 1)];
    double pending[2];        /* u_k evaluated at a due communication point */
    int pendingValid;
    double last[7];           /* h, B, V, delta1, delta2, margin_nu, cbf_slack of the last sample */
    int lastActiveSet, lastSafe, wasUnsafe, lastMarginOk, marginFailed, lastFeasible, wasRelaxed;
    DetourTarget target;      /* the remedy's target after the last sample (committed) */
    DetourTarget pendingTarget; /* its value at a due communication point */
} ModelUserData;

#endif /* CTL_CONTROLLER_STATE_H */
