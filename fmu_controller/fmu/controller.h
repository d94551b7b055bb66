/*
 * controller.h -- what the C files of SafetyController share: the evaluation types and the
 * functions each file offers the others. One file per part of the Python twin:
 *
 *   model.c        the FMI hooks and the timing            component.py (SampledController)
 *   controllers.c  one evaluation of the control law       controllers.py (Controller)
 *   qp.c           the gamma-m QP in closed form           qp.py
 *   multi_qp.c     several obstacles and input limits      multi_qp.py
 *   margin.c       the sampled-data margin                 controllers.py (solve_*_with_margin)
 *   predictor.c    the delay predictor                     component.py (predict_state)
 *   detour.c       the deadlock remedy's supervisor        detour.py (Supervisor)
 *
 * The discrete state (ModelUserData, DetourTarget) is in controller_state.h, which the
 * generated config.h includes; the constants shared with Python in the generated params.h,
 * the math in the generated kernel.h; qp_solver.c is the general QP solver of multi_qp.c.
 */
#ifndef CTL_CONTROLLER_H
#define CTL_CONTROLLER_H

#include "model.h"
#include "kernel.h"
#include "params.h"

/* One evaluation of the controller (controllers.py: ControlOutput). */
typedef struct {
    double u1, u2, h, B, V, delta1, delta2, marginNu, cbfSlack;
    int activeSet, safe, marginOk, feasible;
} Evaluation;

/* One obstacle's CBF row (symbolic.cbf_expressions): L2 u_bar <= b2, and Lf2_B. With
 * barrier 1 the row divided by its fade s (fade; 1 for the paper's barrier): L2 is the
 * kinetic normal Lg2 E that every row shares, b2 = (alpha_B / B - Lf2_B) / s, and Lf2B
 * the undivided Lf2 B (docs/theory.md, section 8). */
typedef struct {
    double h, B, L2[2], b2, Lf2B, fade;
} CbfRow;

/* ---- model.c (component.py: SampledController) ---- */

/* u_{k-back} from the ring of held samples (0 before the first ones). */
void heldBack(ModelInstance *comp, int back, double u[2]);

/* ---- controllers.c (controllers.py: Controller) ---- */

/* Controller.__call__ at the measured (or predicted) state: u_k and the diagnostics, the
 * remedy's target advanced into pendingTarget. Returns 0 on failure (logged). */
int evaluate(ModelInstance *comp, Evaluation *e);
/* n_obstacles, clamped to 1 .. MAX_OBSTACLES (before the range check). */
int nObstacles(ModelInstance *comp);

/* ---- qp.c (qp.py) ---- */

/* qp.gamma_f */
double gammaF(double s, double gamma);
/* qp.solve_closed_form. Returns 0 if no active set satisfies the KKT conditions. */
int solveQP(const double L1[2], double b1, const double L2[2], double b2, double m,
            double ubar[2], double delta[2], int *activeSet);

/* ---- multi_qp.c (multi_qp.py) ---- */

/* multi_qp.solve_multi: the QP of nCbf obstacles (bounds b2) within the box (box[j] < 0:
 * no limit on u_bar_j). Returns 0 on failure (logged). */
int solveMulti(ModelInstance *comp, const double L1[2], double b1, const double L2[2],
               const double *b2, int nCbf, const double box[2], double ubar[2],
               double delta[2], int *activeSet, int *feasible, double *slack);

/* ---- margin.c (controllers.py: the sampled-data margin) ---- */

/* Controller.solve_qp_with_margin (one obstacle, no limits). Returns 1 if certified (then
 * ubar, delta, activeSet and nu hold the tightened solution), 0 to keep the plain one. */
int solveWithMargin(ModelInstance *comp, const double s[5], const double *par,
                    const double *k, double rho_r, const double L1[2], double b1,
                    const double L2[2], double ubar[2], double delta[2], int *activeSet,
                    double *nu);
/* Controller.solve_multi with the margin: every CBF row tightened for the hold; returns
 * as solveWithMargin. */
int solveMultiWithMargin(ModelInstance *comp, const double s[5], const double *par,
                         double rho_r, const double L1[2], double b1, const CbfRow *cbf,
                         int nCbf, const double box[2], double ubar[2], double delta[2],
                         int *activeSet, double *nu);

/* ---- predictor.c (component.py: predict_state) ---- */

/* s advanced over the d held inputs u_{k-d} .. u_{k-1} (RK4). */
void predictState(ModelInstance *comp, double s[5]);

/* ---- detour.c (detour.py: Supervisor) ---- */

/* detour.GOAL with the sides of ``sides`` (NULL: none chosen). */
DetourTarget goalTarget(const int *sides);
/* Supervisor.advance over the keep-out ellipses of the FMU's obstacles (kernel parameter
 * vector par): the target at time t and ``state`` (x, y, theta). */
DetourTarget advanceTarget(ModelInstance *comp, const double *par, const DetourTarget *target,
                           const double state[3], double t);
/* detour.target_frame_state: the pose of s relative to the target pose. */
void targetFrameState(const double s[5], const DetourTarget *t, double out[3]);

#endif /* CTL_CONTROLLER_H */
