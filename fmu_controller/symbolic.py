"""The single definition of the controller math, in sympy.

Everything the controllers need from a measured state is written here once, as
expressions of the polar state (rho, phi, alpha), the Cartesian pose (x, y, theta), the
velocities (v, omega) and the parameters. ``fmu_controller.kernel_codegen`` turns these
expressions into the Python kernel (``_kernel.py``) and the C kernel of the FMU
(``fmu/kernel.c``); the time derivatives and Lie derivatives are taken by sympy, not by
hand. Equation labels refer to the paper (``../shared/paper``).
"""

from __future__ import annotations

import sympy as sp

# ---------------------------------------------------------------------------
# sinc(s) = sin(s)/s and its derivative, as opaque functions: the generated code calls
# numerically careful implementations (series near 0), see fmu_controller.special.


class sinc(sp.Function):  # noqa: N801 - printed as the function name
    """sinc(s) := sin(s)/s, sinc(0) := 1 (paper, after eq. virtual)."""

    nargs = 1

    def fdiff(self, argindex: int = 1) -> sp.Expr:
        return dsinc(self.args[0])


class dsinc(sp.Function):  # noqa: N801
    """d sinc(s)/ds = (s cos s - sin s)/s^2."""

    nargs = 1

    def fdiff(self, argindex: int = 1) -> sp.Expr:
        raise NotImplementedError("second derivative of sinc is not needed by the controllers")


# ---------------------------------------------------------------------------
# Symbols: kernel inputs and parameters, in the order the generated code takes them.

rho, phi, alpha = sp.symbols("rho phi alpha", real=True)
x, y, theta, v, omega = sp.symbols("x y theta v omega", real=True)
INPUTS = (rho, phi, alpha, x, y, theta, v, omega)

lam, k_rho, k_alpha, k_z, k_omega = sp.symbols("lam k_rho k_alpha k_z k_omega", positive=True)
nu, mu, eps = sp.symbols("nu mu eps", positive=True)
H_v, H_omega, alpha_B = sp.symbols("H_v H_omega alpha_B", positive=True)
h_c0, h_cx, h_cy, h_cxx, h_cxy, h_cyy = sp.symbols("h_c0 h_cx h_cy h_cxx h_cxy h_cyy", real=True)
p11, p12, p22 = sp.symbols("p11 p12 p22", real=True)
h_fade = sp.Symbol("h_fade", positive=True)
PARAMETERS = (
    lam, k_rho, k_alpha, k_z, k_omega, nu, mu, eps, H_v, H_omega, alpha_B,
    h_c0, h_cx, h_cy, h_cxx, h_cxy, h_cyy, p11, p12, p22, h_fade,
)  # fmt: skip

#: Coefficients of a further obstacle's quadratic h_i (several obstacles, docs/theory.md
#: section 6): inputs of the obstacle functions, where the kernel has h_c0 ... h_cyy.
c0, cx, cy, cxx, cxy, cyy = sp.symbols("c0 cx cy cxx cxy cyy", real=True)
COEFFICIENTS = (c0, cx, cy, cxx, cxy, cyy)
SAFE_SET = (h_c0, h_cx, h_cy, h_cxx, h_cxy, h_cyy)

# Coordinates of the CLF: chi = (rho, phi, alpha, z, omega_tilde) (Section III-A).
z, omega_tilde = sp.symbols("z omega_tilde", real=True)


def lyapunov_matrix_A() -> sp.Matrix:
    """A of the output-injection form (eq. output-injection), for xi = (alpha, phi)."""
    return sp.Matrix([[-k_alpha, lam * k_rho], [-k_rho, 0]])


def lyapunov_solution() -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """Closed-form P = [[p11, p12], [p12, p22]] with A^T P + P A = -I.

    Used by the C kernel (gains are FMU parameters); the Python side computes P with
    python-control and the tests check both against each other.
    """
    a, b, c = sp.symbols("a b c", real=True)
    P = sp.Matrix([[a, b], [b, c]])
    A = lyapunov_matrix_A()
    residual = A.T * P + P * A + sp.eye(2)
    sol = sp.solve([residual[0, 0], residual[0, 1], residual[1, 1]], [a, b, c], dict=True)[0]
    return tuple(sp.simplify(sol[s]) for s in (a, b, c))


def _kinematics(v_: sp.Expr, omega_: sp.Expr) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(rho', phi', alpha') of the polar kinematics, eq. (WMR-3)."""
    return v_ * sp.cos(alpha), v_ / rho * sp.sin(alpha), omega_ - v_ / rho * sp.sin(alpha)


def _time_derivative(expr: sp.Expr, rates: tuple[sp.Expr, sp.Expr, sp.Expr]) -> sp.Expr:
    """d/dt of a function of (rho, phi, alpha) along the given (rho', phi', alpha')."""
    return sum(sp.diff(expr, q) * r for q, r in zip((rho, phi, alpha), rates, strict=True))


def kernel_expressions() -> dict[str, sp.Expr]:
    """Ordered name -> expression of every kernel output.

    Outputs may use earlier outputs ``z`` and ``omega_tilde`` as symbols; all else is
    in terms of INPUTS and PARAMETERS.
    """
    out: dict[str, sp.Expr] = {}

    # Nominal controller: virtual controls (eq. virtual) and velocity tracking (eq. u).
    v_star = -k_rho * sp.cos(alpha) * rho
    omega_star = -k_alpha * alpha - k_rho * sinc(2 * alpha) * (alpha - lam * phi)
    rates = _kinematics(v, omega)  # along trajectories of the plant (WMR-3)
    v_star_dot = _time_derivative(v_star, rates)
    omega_star_dot = _time_derivative(omega_star, rates)
    out["z"] = (v - v_star) / rho  # z := v_tilde / rho (after eq. errorkinematics)
    out["omega_tilde"] = omega - omega_star
    out["v_star"] = v_star
    out["omega_star"] = omega_star
    out["v_star_dot"] = v_star_dot
    out["omega_star_dot"] = omega_star_dot
    z_dot_drift = -v_star_dot / rho + k_rho * sp.cos(alpha) ** 2 * z - sp.cos(alpha) * z**2
    out["u1_nom"] = v_star_dot - rho * (
        k_rho * sp.cos(alpha) ** 2 * z - sp.cos(alpha) * z**2 + k_z * z
    )  # eq. (u-a)
    out["u2_nom"] = omega_star_dot - k_omega * omega_tilde  # eq. (u-b)

    # Strict Lyapunov function (eqs. V1, Lyap, Lyap2) and the CLF calV.
    V1 = (rho**2 + lam * phi**2 + alpha**2) / 2
    xi = sp.Matrix([alpha, phi])
    P = sp.Matrix([[p11, p12], [p12, p22]])
    V2 = (xi.T * P * xi)[0, 0]
    V = nu * V1 + V2
    U = (z**2 / k_z + omega_tilde**2 / k_omega) / 2
    calV = mu * sp.log(V + 1) + U
    # f of eq. (errorkinematics): the polar kinematics under (v, omega) = (v*, omega*).
    f = (
        -k_rho * sp.cos(alpha) ** 2 * rho,
        -k_rho * sinc(2 * alpha) * alpha,
        -k_alpha * alpha + lam * k_rho * sinc(2 * alpha) * phi,
    )
    LfV = _time_derivative(V, f)
    out["V1"] = V1
    out["V2"] = V2
    out["V"] = V
    out["calV"] = calV
    out["LfV"] = LfV
    # Decay term of the CLF constraint. Printed: eps LfV/(V+1) - |zeta|^2/2, which is
    # negative; we use its negative (docs/theory.md, "sign of alpha").
    out["alpha_clf"] = (z**2 + omega_tilde**2) / 2 - eps * LfV / (V + 1)
    # Lie derivatives of calV along f1, g1 (Section III-C); chi = (rho, phi, alpha, z, wt).
    f1 = (*rates, z_dot_drift, -omega_star_dot)
    chi = (rho, phi, alpha, z, omega_tilde)
    out["Lf1_calV"] = sum(sp.diff(calV, c) * fc for c, fc in zip(chi, f1, strict=True))
    out["Lg1_calV_1"] = sp.diff(calV, z)
    out["Lg1_calV_2"] = sp.diff(calV, omega_tilde)

    out.update(cbf_expressions(SAFE_SET))
    return out


def quadratic(coefficients: tuple[sp.Expr, ...]) -> sp.Expr:
    """h(x, y) = c0 + cx x + cy y + cxx x^2 + cxy x y + cyy y^2 (Proposition 4)."""
    k0, kx, ky, kxx, kxy, kyy = coefficients
    return k0 + kx * x + ky * y + kxx * x**2 + kxy * x * y + kyy * y**2


def fade(h: sp.Expr) -> sp.Expr:
    """s(h) = h_fade / (h_fade + h): the weight of the kinetic term of the faded CBF;
    s(0) = 1, decreasing, s -> h_fade / h far from the obstacle (docs/theory.md, section 8)."""
    return h_fade / (h_fade + h)


def cbf_expressions(coefficients: tuple[sp.Expr, ...], faded: bool = False) -> dict[str, sp.Expr]:
    """The reciprocal CBF of one quadratic safe set and its Lie derivatives.

    The paper's (``faded`` False): B = 1/h + eta^T H eta by integrator backstepping
    (Theorem 1, Proposition 4); one such B_i per obstacle with several obstacles
    (docs/theory.md, section 6). Faded: B = 1/h + s(h) eta^T H eta with the fade
    s = ``fade(h)`` (docs/theory.md, section 8); its further outputs are ``fade`` (s) and
    the kinetic normal ``Lg2_E_1``, ``Lg2_E_2`` of E = eta^T H eta, with Lg2 B = s Lg2 E:
    the CBF rows of every obstacle are parallel to Lg2 E.
    """
    h = quadratic(coefficients)
    kinetic = H_v * v**2 + H_omega * omega**2
    if not faded:
        B = 1 / h + H_v * v**2 + H_omega * omega**2
    else:
        B = 1 / h + fade(h) * kinetic
    f2 = (v * sp.cos(theta), v * sp.sin(theta))  # (x', y'); B does not depend on theta
    out = {
        "h": h,
        "B": B,
        "Lf2_B": sp.diff(B, x) * f2[0] + sp.diff(B, y) * f2[1],
        "Lg2_B_1": sp.diff(B, v) * rho,  # g2 = [0; diag(rho, 1)]
        "Lg2_B_2": sp.diff(B, omega),
        "alpha_B_term": alpha_B / B,  # alpha_B(1/B) with alpha_B(s) = alpha_B s
    }
    if faded:
        out["fade"] = fade(h)
        out["Lg2_E_1"] = sp.diff(kinetic, v) * rho
        out["Lg2_E_2"] = sp.diff(kinetic, omega)
    return out


OUTPUTS = tuple(kernel_expressions().keys())
#: Inputs and outputs of the per-obstacle CBF function (obstacles 2 .. N).
OBSTACLE_INPUTS = (rho, x, y, theta, v, omega, *COEFFICIENTS)
OBSTACLE_OUTPUTS = tuple(cbf_expressions(COEFFICIENTS).keys())
#: Outputs of the per-obstacle function of the faded CBF (every obstacle, obstacle 1 too).
OBSTACLE_FADE_OUTPUTS = tuple(cbf_expressions(COEFFICIENTS, faded=True).keys())


# ---------------------------------------------------------------------------
# Sampled-data margin of the CBF condition (docs/theory.md, section 5).
# Over a hold interval of length T with |u1| <= U1, |u2| <= U2 the state stays in a box
# around the sample; the expressions bound h, B and d^2/dt^2 of B's h-part over it.

U1, U2, T_hold = sp.symbols("U1 U2 T_hold", nonnegative=True)
MARGIN_INPUTS = (x, y, v, omega, U1, U2, T_hold)
OBSTACLE_MARGIN_INPUTS = (*MARGIN_INPUTS, *COEFFICIENTS)


def margin_expressions(
    coefficients: tuple[sp.Expr, ...] = SAFE_SET, faded: bool = False
) -> dict[str, sp.Expr]:
    """Ordered name -> expression: h_lo, B_hi (bounds over the interval) and nu_B, for the
    quadratic safe set with ``coefficients`` (default: the kernel's h_c0 ... h_cyy) and
    the paper's CBF (docs/theory.md section 5) or the faded one (section 8)."""
    h = quadratic(coefficients)
    grad_norm = sp.sqrt(sp.diff(h, x) ** 2 + sp.diff(h, y) ** 2)
    _, _, _, kxx, kxy, kyy = coefficients
    a, b, c = 2 * kxx, kxy, 2 * kyy  # Hessian of h, constant
    hess_norm = sp.Abs(a + c) / 2 + sp.sqrt(((a - c) / 2) ** 2 + b**2)
    v_hi = sp.Abs(v) + U1 * T_hold
    omega_hi = sp.Abs(omega) + U2 * T_hold
    dist = sp.Abs(v) * T_hold + U1 * T_hold**2 / 2  # |p(t) - p_k|
    grad_hi = grad_norm + hess_norm * dist
    h_lo = h - grad_norm * dist - hess_norm * dist**2 / 2
    hdot_hi = grad_hi * v_hi
    hddot_hi = hess_norm * v_hi**2 + grad_hi * (U1 + v_hi * omega_hi)
    if faded:
        # B = 1/h + s(h) E: d/dt Bdot = -h''/h^2 + 2 h'^2/h^3 + E (s'' h'^2 + s' h'')
        # + 2 s' h' E' + s E'', with s <= s(h_lo), |s'| <= h_fade / (h_fade + h_lo)^2 and
        # 0 < s'' <= 2 h_fade / (h_fade + h_lo)^3 for h >= h_lo (docs/theory.md, section 8).
        s_hi = fade(h_lo)
        ds_hi = h_fade / (h_fade + h_lo) ** 2
        dds_hi = 2 * h_fade / (h_fade + h_lo) ** 3
        kinetic_hi = H_v * v_hi**2 + H_omega * omega_hi**2
        power_hi = 2 * (H_v * v_hi * U1 + H_omega * omega_hi * U2)
        B_hi = 1 / h_lo + s_hi * kinetic_hi
        nu_B = T_hold * (
            hddot_hi / h_lo**2
            + 2 * hdot_hi**2 / h_lo**3
            + kinetic_hi * (dds_hi * hdot_hi**2 + ds_hi * hddot_hi)
            + 2 * ds_hi * hdot_hi * power_hi
            + s_hi * 2 * (H_v * U1**2 + H_omega * U2**2)
        )
        return {"h_lo": h_lo, "B_hi": B_hi, "nu_B": nu_B}
    B_hi = 1 / h_lo + H_v * v_hi**2 + H_omega * omega_hi**2
    nu_B = T_hold * (hddot_hi / h_lo**2 + 2 * hdot_hi**2 / h_lo**3
                     + 2 * (H_v * U1**2 + H_omega * U2**2))  # fmt: skip
    return {"h_lo": h_lo, "B_hi": B_hi, "nu_B": nu_B}


MARGIN_OUTPUTS = tuple(margin_expressions().keys())


# ---------------------------------------------------------------------------
# Geometry of the deadlock remedy (docs/theory.md, section 7): a keep-out ellipse
# h = (p - c)^T Q (p - c) + h_min, Q > 0, h_min < 0, in its normalized coordinates
# q = M (p - c), M = (Q / -h_min)^(1/2), where it is the unit disk; and h along a segment.

ax, ay, bx, by = sp.symbols("ax ay bx by", real=True)
FRAME_INPUTS = COEFFICIENTS
SEGMENT_INPUTS = (ax, ay, bx, by, *COEFFICIENTS)


def frame_expressions(coefficients: tuple[sp.Expr, ...] = COEFFICIENTS) -> dict[str, sp.Expr]:
    """Ordered name -> expression: det Q, the center, h_min = h(center) and the entries of
    M = (Q / -h_min)^(1/2) and of M^-1 (symmetric 2x2 square root, valid for Q > 0 and
    h_min < 0, i.e. a keep-out ellipse)."""
    k0, kx, ky, kxx, kxy, kyy = coefficients
    det = kxx * kyy - kxy**2 / 4
    xc = (kxy * ky - 2 * kyy * kx) / (4 * det)  # -Q^-1 (cx, cy) / 2
    yc = (kxy * kx - 2 * kxx * ky) / (4 * det)
    h_min = k0 + (kx * xc + ky * yc) / 2
    n11, n12, n22 = kxx / -h_min, kxy / 2 / -h_min, kyy / -h_min  # N = Q / -h_min
    s = sp.sqrt(n11 * n22 - n12**2)  # sqrt(det N)
    t = sp.sqrt(n11 + n22 + 2 * s)  # sqrt(N) = (N + sqrt(det N) I) / t
    m11, m12, m22 = (n11 + s) / t, n12 / t, (n22 + s) / t
    dm = m11 * m22 - m12**2
    return {
        "det_Q": det,
        "xc": xc,
        "yc": yc,
        "h_min": h_min,
        "m11": m11,
        "m12": m12,
        "m22": m22,
        "i11": m22 / dm,
        "i12": -m12 / dm,
        "i22": m11 / dm,
    }


def segment_expressions(coefficients: tuple[sp.Expr, ...] = COEFFICIENTS) -> dict[str, sp.Expr]:
    """h(a + s (b - a)) = h0 + h1 s + h2 s^2 along the segment from a to b, s in [0, 1]."""
    h = quadratic(coefficients)
    s = sp.Symbol("s", real=True)
    along = sp.expand(h.subs({x: ax + s * (bx - ax), y: ay + s * (by - ay)}, simultaneous=True))
    return {f"h{i}": along.coeff(s, i) for i in range(3)}


FRAME_OUTPUTS = tuple(frame_expressions().keys())
SEGMENT_OUTPUTS = tuple(segment_expressions().keys())
