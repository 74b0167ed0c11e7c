"""The traction controller as plain C for a control board (docs/model.md §14).

For one rover on one terrain, :func:`traction_function` builds a CasADi function

    traction(s, u, udot, c_prev) -> (tau, status, c)

that does at one state what the Python tool does with ``Kinematics.assemble``,
``RoverModel.evaluate`` and ``TractionController.solve`` (objective 'loss', paper eq. 69):

1. a fixed number of Newton steps on the closure Φ(c) = 0 from the previous call's
   coordinates ``c_prev`` (the warm start), with the reference entry set to ``s`` and the same
   0.3 rad step damping as ``assemble``;
2. eq. 54's terms and the ground-force maps (G, Gn, H by symbolic QR solves with Φ_p);
3. the eq. 69 QP with the same L1-slack rows as ``traction.py``: first in closed form at the
   active sets that cover most states (eq. 54 alone; eq. 54 and one more row or motor
   bound; eq. 54 unmet with every torque clipped), each accepted only where the KKT
   conditions hold (:func:`_closed_form`, NOTES_qp.md); elsewhere by CasADi's ``qrqp``
   (an active-set solver whose C CasADi generates; qpOASES's cannot be generated);
4. the same infeasibility report as ``TractionController.solve``, as a bit mask.

:func:`codegen_traction` writes that function as C (``traction.c``, ``traction.h``: static
work arrays, no heap), a hand-written ``harness.c`` and a README into a folder.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from rover_opt.rover.dynamics import GRAVITY, RoverModel
from rover_opt.rover.traction import PENALTY, SLACK_TOL

#: Newton steps on the closure per call, chosen by measurement (docs/model.md §14): along
#: CEDRA's reference crossing of the bump at the route's 1 mm spacing, warm-started from the
#: previous pose, 1, 2, 3 steps leave at most 1.3e-5, 7.8e-10, 4.4e-16 m (Python's
#: ``assemble`` stops below 1e-12 m).
NEWTON_STEPS = 3
#: Residual (m) above which the status reports that the closure did not converge.
CLOSURE_TOL = 1e-9
#: qrqp iterations per try: warm-started it needs a few; a try that cycles is cut short
#: and retried cold (see :meth:`TractionCode.step`).
QP_MAX_ITER = 100
#: Absolute floor of the torque comparison, N·m: |Δτ| ≤ tol·max(|τ|, TAU_FLOOR). qrqp and
#: qpOASES stop at their own tolerances; torques near zero then differ by ~1e-11 N·m.
TAU_FLOOR = 1e-3
#: Most wheels the status mask names (3 bits each, then the global bits).
MAX_WHEELS = 8

# Status bits. Wheel j (0-based, the description's order): lift-off 1 << 3j, slip 1 << 3j+1,
# motor 1 << 3j+2. Then the global ones:
WHEEL_MASK = (1 << 24) - 1  # the wheel bits
BIT_DRIVE = 1 << 24      # eq. 54 not met at the wanted u̇ (its slack pair is non-zero)
BIT_CLOSURE = 1 << 25    # the Newton steps left a closure residual above CLOSURE_TOL
BIT_SOLVER = 1 << 26     # the QP solver failed (set by the C caller from the return code)
KINDS = ("lift-off", "slip", "motor")


def wheel_bit(j: int, kind: str) -> int:
    """The status bit of wheel ``j`` (0-based) for ``kind`` in :data:`KINDS`."""
    return 1 << (3 * j + KINDS.index(kind))


def decode_status(status: int, wheel_names: list[str]) -> set[tuple[str, str]]:
    """The (wheel, kind) pairs a status names; ('*', 'drive'|'closure'|'solver') for the
    global bits."""
    out = {(w, k) for j, w in enumerate(wheel_names) for k in KINDS
           if status & wheel_bit(j, k)}
    for bit, k in ((BIT_DRIVE, "drive"), (BIT_CLOSURE, "closure"), (BIT_SOLVER, "solver")):
        if status & bit:
            out.add(("*", k))
    return out


def _newton(model: RoverModel, s: ca.SX, c0: ca.SX, theta: np.ndarray, steps: int
            ) -> tuple[ca.SX, ca.SX]:
    """``steps`` damped Newton steps on Φ(c) = 0 at reference position ``s`` from ``c0``;
    returns c and the largest closure residual there (m)."""
    kin = model.kin
    c = ca.SX(c0)
    c[kin.ref] = s
    idx = kin.unknown
    for _ in range(steps):
        out = kin.closure(c=c, theta=theta)
        dp = ca.solve(out["phi_p"], -out["phi"])  # SX: symbolic QR, no LAPACK
        # The damping of Kinematics.assemble: no angle moves more than 0.3 rad at once.
        scale = ca.fmin(1.0, 0.3 / ca.fmax(ca.mmax(ca.fabs(dp)), 1e-300))
        for k, i in enumerate(idx):
            c[i] = c[i] + scale * dp[k]
    res = ca.mmax(ca.fabs(kin.closure(c=c, theta=theta)["phi"]))
    return c, res


def _terms(model: RoverModel, c: ca.SX, theta: np.ndarray) -> dict[str, ca.SX]:
    """The :class:`~rover_opt.rover.dynamics.Terms` of ``RoverModel.terms`` in SX (symbolic QR
    solves instead of LAPACK's LU, so that C can be generated)."""
    kin, nc = model.kin, model.nc
    cl = kin.closure(c=c, theta=theta)
    Jp, Js, g_s, dg_s = cl["phi_p"], cl["phi_s"], cl["g_s"], cl["dg_s"]
    P = ca.DM.zeros(nc, nc - 1)
    for k, i in enumerate(kin.unknown):
        P[i, k] = 1
    e = ca.DM.zeros(nc)
    e[kin.ref] = 1
    # G and Gn share Φ_p: one solve with both right-hand sides.
    sol = ca.solve(Jp, ca.horzcat(-Js * g_s, -cl["phi_zeta"]))
    G = ca.mtimes(P, sol[:, 0]) + e * g_s
    Gn = ca.mtimes(P, sol[:, 1:])
    jt = kin.closure_rate(c=c, G=G, theta=theta)["dphi_G"]
    H = ca.mtimes(P, ca.solve(Jp, -(jt + Js * dg_s))) + e * dg_s
    rows = model.kane_rows(c=c, G=G, H=H, Gn=Gn, theta=theta)
    return model.eliminate(rows["Mr"], rows["Nr"], rows["Wr"], rows["kKr"], rows["Er"])


def _saturated(At: ca.SX, lba: ca.SX, lbx: ca.SX, ubx: ca.SX, hinv: ca.DM, nx: int,
               nrow: int, ok_out: ca.SX, x_out: ca.SX, lam_out: ca.SX
               ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The guesses for states where eq. 54 cannot be met (:func:`_closed_form`), taken where
    ``ok_out`` is not yet set."""
    nw = At.shape[1]
    # Eq. 54 unmet (the motors cannot give b): its multiplier at ±PENALTY, the τ problem
    # then separable, τ = clip(±PENALTY·H⁻¹E, ±lim), its gap in one slack of the pair.
    E, b = At[0, :].T, lba[0]
    for sgn in (1.0, -1.0):
        y0 = sgn * PENALTY
        tau = ca.fmin(ubx[:nw], ca.fmax(lbx[:nw], y0 * hinv * E))
        gap = b - ca.dot(E, tau)  # s+ − s−
        ok = sgn * gap >= 0
        ok = ca.logic_and(ok, ca.mmin(ca.mtimes(At[1:, :], tau) - lba[1:]) >= 0)
        x = ca.vertcat(tau, ca.fmax(gap, 0), ca.fmax(-gap, 0), ca.SX.zeros(nx - nw - 2))
        lam_x = ca.vertcat(y0 * E - tau / hinv, -(PENALTY - y0), -(PENALTY + y0),
                           -PENALTY * ca.SX.ones(nx - nw - 2))
        lam_a = ca.vertcat(-y0, ca.SX.zeros(nrow - 1))
        first = ca.logic_not(ok_out)
        ok_out = ca.logic_or(ok_out, ok)
        x_out = ca.if_else(ca.logic_and(first, ok), x, x_out)
        lam_out = ca.if_else(ca.logic_and(first, ok), ca.vertcat(lam_x, lam_a), lam_out)
    return ok_out, x_out, lam_out


def _closed_form(nw: int, nx: int, nrow: int, h: np.ndarray, name: str, extra: bool
                 ) -> ca.Function:
    """``(A, lba, lbx, ubx) -> ok, x, lam``: the eq. 69 QP's solution in closed form at a
    guessed active set, verified by the KKT conditions (NOTES_qp.md).

    The first guesses keep every slack at zero (a feasible state) and hold eq. 54
    (E·τ = b) plus, with ``extra``, one more constraint k: a row a_k·τ ≥ lo_k or a motor
    bound ±τ_j ≤ lim_j (``extra`` False: eq. 54 alone). With C the held constraints'
    τ-rows and r their right-hand sides, the equality-constrained QP gives τ = H⁻¹Cᵀy with
    (C·H⁻¹·Cᵀ)·y = r (H = diag(h), the copper loss). That τ is *the* optimum of the convex
    QP exactly when it is primal feasible (every other row with zero slack, every other
    bound) and dual feasible (|y_54| ≤ PENALTY: the eq. 54 slack pair's reduced costs
    PENALTY ∓ y_54 ≥ 0; a row's 0 ≤ y_k ≤ PENALTY; a bound's y_k ≥ 0); both are checked
    without a tolerance, so an ``ok`` answer is the QP's unique τ to rounding, and anything
    else goes further. The first guess that passes is taken.

    With ``extra`` there are two more guesses, for states where eq. 54 cannot be met: its
    multiplier at ±PENALTY, τ = clip(±PENALTY·H⁻¹E, ±lim) (the minimiser of the then
    separable problem over the motor box), accepted when every row holds with zero slack and
    the gap b − E·τ has the multiplier's sign.

    The multipliers are returned in qrqp's convention (∇f + Aᵀλ_a + λ_x = 0): they are the
    next call's warm start should it reach qrqp."""
    A = ca.SX.sym("A", nrow, nx)
    lba, lbx, ubx = ca.SX.sym("lba", nrow), ca.SX.sym("lbx", nx), ca.SX.sym("ubx", nx)
    hinv = ca.DM(1.0 / h)
    At = A[:, :nw]
    # Every constraint in τ-space, as a ≥ r: rows 0 (eq. 54, held always) .. nrow-1, then
    # the lower bounds τ_j ≥ −lim_j and the upper ones −τ_j ≥ −lim_j.
    eye = ca.DM.eye(nw)
    cons = ([(At[i, :].T, lba[i]) for i in range(nrow)]
            + [(eye[:, j], lbx[j]) for j in range(nw)]
            + [(-eye[:, j], -ubx[j]) for j in range(nw)])
    sets = [(k,) for k in range(1, len(cons))] if extra else [()]
    ok_out, x_out, lam_out = ca.SX(0), ca.SX.zeros(nx), ca.SX.zeros(nx + nrow)
    for extra_k in reversed(sets):  # the first that passes wins: build from the last
        act = (0,) + extra_k
        C = ca.horzcat(*[cons[k][0] for k in act])  # nw × |act|
        r = ca.vertcat(*[cons[k][1] for k in act])
        M = ca.mtimes(C.T, hinv * C) if len(act) > 1 else ca.dot(C, hinv * C)
        if len(act) == 1:
            ok = M > 0
            y = r / ca.fmax(M, 1e-300)
        else:  # 2×2: Cramer's rule
            det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
            ok = ca.fabs(det) > 1e-12 * ca.fabs(M[0, 0] * M[1, 1])
            dd = ca.if_else(ok, det, 1.0)
            y = ca.vertcat((M[1, 1] * r[0] - M[0, 1] * r[1]) / dd,
                           (M[0, 0] * r[1] - M[1, 0] * r[0]) / dd)
        tau = hinv * ca.mtimes(C, y)
        slack = [ca.dot(cons[k][0], tau) - cons[k][1] for k in range(1, len(cons))
                 if k not in act]
        ok = ca.logic_and(ok, ca.mmin(ca.vertcat(*slack)) >= 0)
        ok = ca.logic_and(ok, PENALTY - ca.fabs(y[0]) >= 0)
        lam_a = ca.SX.zeros(nrow)
        lam_a[0] = -y[0]
        lam_x = ca.vertcat(ca.SX.zeros(nw), -(PENALTY - y[0]), -(PENALTY + y[0]),
                           -PENALTY * ca.SX.ones(nx - nw - 2))
        for m, k in enumerate(act[1:], start=1):
            ok = ca.logic_and(ok, y[m] >= 0)
            if k < nrow:  # a row: its slack's reduced cost PENALTY − y_k ≥ 0 too
                ok = ca.logic_and(ok, PENALTY - y[m] >= 0)
                lam_a[k] = -y[m]
                lam_x[nw + 2 + (k - 1)] = -(PENALTY - y[m])
            elif k < nrow + nw:
                lam_x[k - nrow] = -y[m]
            else:
                lam_x[k - nrow - nw] = y[m]
        x = ca.vertcat(tau, ca.SX.zeros(nx - nw))
        ok_out = ca.if_else(ok, 1, ok_out)
        x_out = ca.if_else(ok, x, x_out)
        lam_out = ca.if_else(ok, ca.vertcat(lam_x, lam_a), lam_out)
    if extra:
        ok_out, x_out, lam_out = _saturated(At, lba, lbx, ubx, hinv, nx, nrow,
                                            ok_out, x_out, lam_out)
    return ca.Function(name, [A, lba, lbx, ubx], [ok_out, x_out, lam_out], {"cse": True})


def _closed_pick(nw: int, nx: int, nrow: int, h: np.ndarray, name: str) -> ca.Function:
    """``(A, lba, lbx, ubx) -> ok, x, lam``: the guess of eq. 54 plus the one constraint that
    eq. 54's least-loss split τ₁ = κ·H⁻¹E violates most, verified as in
    :func:`_closed_form` (same KKT checks, no tolerance).

    If the optimum holds eq. 54 and one more constraint k with y_k > 0, τ₁ violates k (were
    τ₁ feasible for k, it would minimise the loss under eq. 54 and k). So this one guess,
    a tenth of the code of all of them, finds most such states; where it does not, the
    full set of :func:`_closed_form` follows. The two guesses for eq. 54 unmet follow
    here too (:func:`_saturated`)."""
    A = ca.SX.sym("A", nrow, nx)
    lba, lbx, ubx = ca.SX.sym("lba", nrow), ca.SX.sym("lbx", nx), ca.SX.sym("ubx", nx)
    hinv = ca.DM(1.0 / h)
    At = A[:, :nw]
    E, b = At[0, :].T, lba[0]
    eye = ca.DM.eye(nw)
    cons = ([(At[i, :].T, lba[i]) for i in range(1, nrow)]
            + [(eye[:, j], lbx[j]) for j in range(nw)]
            + [(-eye[:, j], -ubx[j]) for j in range(nw)])
    den = ca.dot(E, hinv * E)
    tau1 = b / ca.fmax(den, 1e-300) * hinv * E
    sig = [ca.dot(a, tau1) - r for a, r in cons]
    # The most violated constraint, as a one-hot vector (straight-line code: no indexing).
    best = sig[0]
    for k in range(1, len(cons)):
        best = ca.fmin(best, sig[k])
    hot, taken = [], ca.SX(0)
    for k in range(len(cons)):
        hk = ca.logic_and(ca.logic_not(taken), sig[k] == best)
        hot.append(hk)
        taken = ca.logic_or(taken, hk)
    a_k = sum((ca.if_else(hot[k], cons[k][0], ca.DM.zeros(nw)) for k in range(len(cons))),
              ca.SX.zeros(nw))
    r_k = sum((ca.if_else(hot[k], cons[k][1], 0) for k in range(len(cons))), ca.SX(0))
    m00, m01, m11 = den, ca.dot(E, hinv * a_k), ca.dot(a_k, hinv * a_k)
    det = m00 * m11 - m01 * m01
    ok = ca.logic_and(den > 0, ca.fabs(det) > 1e-12 * ca.fabs(m00 * m11))
    dd = ca.if_else(ok, det, 1.0)
    y0 = (m11 * b - m01 * r_k) / dd
    yk = (m00 * r_k - m01 * b) / dd
    tau = hinv * (y0 * E + yk * a_k)
    rest = [ca.if_else(hot[k], 0, ca.dot(a, tau) - r) for k, (a, r) in enumerate(cons)]
    ok = ca.logic_and(ok, ca.logic_and(best < 0, ca.mmin(ca.vertcat(*rest)) >= 0))
    ok = ca.logic_and(ok, ca.logic_and(PENALTY - ca.fabs(y0) >= 0, yk >= 0))
    is_row = sum((ca.if_else(hot[k], 1, 0) for k in range(nrow - 1)), ca.SX(0))
    ok = ca.logic_and(ok, ca.logic_or(is_row == 0, PENALTY - yk >= 0))
    lam_a = ca.vertcat(-y0, *[ca.if_else(hot[k], -yk, 0) for k in range(nrow - 1)])
    lam_slack = [ca.if_else(hot[k], -(PENALTY - yk), -PENALTY) for k in range(nrow - 1)]
    lam_tau = [ca.if_else(hot[nrow - 1 + j], -yk, 0) + ca.if_else(hot[nrow - 1 + nw + j], yk, 0)
               for j in range(nw)]
    lam_x = ca.vertcat(*lam_tau, -(PENALTY - y0), -(PENALTY + y0), *lam_slack)
    x = ca.vertcat(tau, ca.SX.zeros(nx - nw))
    ok, x, lam = _saturated(At, lba, lbx, ubx, hinv, nx, nrow, ok, x,
                            ca.vertcat(lam_x, lam_a))
    return ca.Function(name, [A, lba, lbx, ubx], [ok, x, lam], {"cse": True})


@dataclass(frozen=True)
class TractionCode:
    """The controller as a CasADi function, with what its C caller needs.

    Attributes
    ----------
    function : casadi.Function
        ``traction(s, u, udot, c_prev, lam_prev) -> (tau, status, c, lam)``: s the reference
        position along its path (m), u (m/s), udot (m/s²), c_prev and c (nc,) coordinates
        (m, rad), lam_prev and lam (n_lam,) the QP's multipliers (its warm start; zeros for a
        cold start), tau (nw,) planar torques (N·m), status the bit mask of
        :func:`wheel_bit`, :data:`BIT_DRIVE`, :data:`BIT_CLOSURE` (an integer held in a
        double). It raises (the C returns non-zero) when qrqp fails (it is called only where
        no closed form of :func:`_closed_form` holds).
    c_start : ndarray
        The assembled pose at ``s_start``: the first call's ``c_prev``.
    s_start, s_end : float
        The default route of the reference wheel (``Kinematics.route``), m.
    speed : float
        The rover's drive speed, m/s (the built-in benchmark route's speed).
    newton_steps : int
    pre : casadi.Function
        ``(s, u, udot, c_prev) -> c, residual, A, lba, uba, lbx, ubx, N0, f0, Ntau, ftau,
        lim``: the pose and the QP's data (checks compare solvers on it).
    H, g : ndarray
        The QP's constant Hessian and gradient.
    """

    function: ca.Function
    c_start: np.ndarray
    s_start: float
    s_end: float
    speed: float
    newton_steps: int
    pre: ca.Function
    H: np.ndarray
    g: np.ndarray

    @property
    def lam_slack(self) -> np.ndarray:
        """The third start: every slack at its bound (the active set of a feasible state)."""
        lam = np.zeros(self.n_lam)
        nw = self.function.size1_out(0)
        lam[nw:self.H.shape[0]] = -PENALTY
        return lam

    @property
    def n_lam(self) -> int:
        """Length of the multiplier vector (QP variables + rows)."""
        return int(self.function.size1_in(4))

    def step(self, s: float, u: float, udot: float, c_prev: np.ndarray,
             lam_prev: np.ndarray | None = None
             ) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
        """One call as the C harness makes it: warm-started, retried cold if qrqp fails,
        and on a second failure NaN torques, :data:`BIT_SOLVER`, and the previous pose kept.

        Returns
        -------
        tau : ndarray (nw,)
            N·m.
        status : int
        c : ndarray (nc,)
            The pose for the next call.
        lam : ndarray (n_lam,)
            The multipliers for the next call.
        """
        zero = np.zeros(self.n_lam)
        tries = ([] if lam_prev is None else [np.asarray(lam_prev, float)]) + [zero,
                                                                               self.lam_slack]
        for lam0 in tries:
            try:
                tau, st, c, lam = self.function(s, u, udot, c_prev, lam0)
            except RuntimeError:
                continue
            return (np.asarray(tau).ravel(), int(st), np.asarray(c).ravel(),
                    np.asarray(lam).ravel())
        nw = self.function.size1_out(0)
        return np.full(nw, np.nan), BIT_SOLVER, np.asarray(c_prev, float), zero


def traction_function(model: RoverModel, theta: np.ndarray | None = None,
                      newton_steps: int = NEWTON_STEPS, mu: float | None = None,
                      N_min: float | None = None, name: str = "traction") -> TractionCode:
    """Build ``traction(s, u, udot, c_prev) -> (tau, status, c)`` for one rover.

    Parameters
    ----------
    model : RoverModel
        Any description on any terrain (its path is inlined: offset paths as expressions,
        envelope paths as B-spline tables).
    theta : ndarray, optional
        Parameter values (default: the description's), fixed in the code.
    newton_steps : int
        Newton steps on the closure per call (the warm start is the previous call's c).
    mu, N_min : float, optional
        Override the description's friction coefficient and least normal force (N), as
        :class:`~rover_opt.rover.traction.TractionController` does.
    name : str
        The C function's name.

    Returns
    -------
    TractionCode

    Notes
    -----
    ``s`` is the reference wheel's path parameter, the abscissa ``Kinematics.assemble`` and
    ``simulate.build_route`` take: its contact abscissa x_ref (m) on an offset path, the
    parameter σ = X_start + arc length of its centre path (m) on an envelope path.
    """
    if model.nw > MAX_WHEELS:
        raise ValueError(f"at most {MAX_WHEELS} wheels fit the status mask, got {model.nw}")
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    R = model.rover
    nw, nc = model.nw, model.nc
    mu = R.ground.mu if mu is None else float(mu)
    N_min = R.ground.N_min if N_min is None else float(N_min)
    n = model.counts
    mot = R.motors

    s, u, udot = ca.SX.sym("s"), ca.SX.sym("u"), ca.SX.sym("udot")
    c_prev = ca.SX.sym("c_prev", nc)
    c, resid = _newton(model, s, c_prev, th, newton_steps)
    t = _terms(model, c, th)
    E = t["E"]
    N0 = t["Nx0"] + t["Nx2"] * u**2
    f0 = t["fx0"] + t["fx2"] * u**2
    Nt, ft = t["Ntau"], t["ftau"]
    drive = t["M"] * udot + t["N"] * u**2 + GRAVITY * t["W"] + t["kK"]
    lim = n * mot.stall_torque * ca.fmax(0, 1 - ca.fabs(E * u) / mot.no_load_speed)

    # The QP of TractionController.solve, row for row: x = [τ, eom slack pair, 3·nw slacks].
    nx, nrow = 4 * nw + 2, 1 + 3 * nw
    # Structurally sparse (the slack columns are unit vectors): qrqp's sparse QR of the KKT
    # system then costs a fraction of a dense one.
    A = ca.SX(nrow, nx)
    A[0, :nw] = E.T
    A[0, nw] = 1.0
    A[0, nw + 1] = -1.0
    lba = ca.SX.zeros(nrow)
    lba[0] = drive
    uba = ca.SX(ca.DM.inf(nrow))
    uba[0] = drive
    sl = nw + 2
    blocks = [(Nt, N_min - N0), (mu * Nt - ft, f0 - mu * N0), (mu * Nt + ft, -f0 - mu * N0)]
    for k, (Ak, lo) in enumerate(blocks):
        r0 = 1 + k * nw
        A[r0:r0 + nw, :nw] = Ak
        for j in range(nw):
            A[r0 + j, sl + k * nw + j] = 1.0
        lba[r0:r0 + nw] = lo
    lbx = ca.vertcat(-lim, ca.DM.zeros(3 * nw + 2))
    ubx = ca.vertcat(lim, ca.DM.inf(3 * nw + 2))
    pre = ca.Function(f"{name}_pre", [s, u, udot, c_prev],
                      [c, resid, A, lba, uba, lbx, ubx, N0, f0, Nt, ft, lim],
                      {"cse": True})

    Hq = ca.DM(nx, nx)  # structurally diagonal, as A is sparse
    for j in range(nw):
        Hq[j, j] = 2 * mot.loss_coefficient / n[j]
    gq = ca.DM(np.concatenate([np.zeros(nw), PENALTY * np.ones(3 * nw + 2)]))
    qp = ca.conic(f"{name}_qp", "qrqp",
                  {"h": Hq.sparsity(), "a": A.sparsity()},
                  {"print_iter": False, "print_header": False, "print_info": False,
                   "error_on_fail": True, "max_iter": QP_MAX_ITER})

    # The report of TractionController.assess / solve, as bits.
    x = ca.SX.sym("x", nx)
    r_, N0s, f0s = ca.SX.sym("resid"), ca.SX.sym("N0", nw), ca.SX.sym("f0", nw)
    Nts, fts, lims = ca.SX.sym("Nt", nw, nw), ca.SX.sym("ft", nw, nw), ca.SX.sym("lim", nw)
    tau = x[:nw]
    Nf = N0s + ca.mtimes(Nts, tau)
    ff = f0s + ca.mtimes(fts, tau)
    eom = ca.fabs(x[nw] - x[nw + 1]) > SLACK_TOL
    status = ca.SX(0)
    for j in range(nw):
        lift = Nf[j] < N_min - SLACK_TOL
        slip = ca.logic_and(ca.logic_not(lift), ca.fabs(ff[j]) > mu * Nf[j] + SLACK_TOL)
        # Motor: over its limit, or at its limit while eq. 54 is unmet (traction.py).
        motor = ca.logic_or(ca.fabs(tau[j]) > lims[j] + SLACK_TOL,
                            ca.logic_and(eom, ca.fabs(ca.fabs(tau[j]) - lims[j]) < 1e-6))
        status += (ca.if_else(lift, wheel_bit(j, "lift-off"), 0)
                   + ca.if_else(slip, wheel_bit(j, "slip"), 0)
                   + ca.if_else(motor, wheel_bit(j, "motor"), 0))
    status += ca.if_else(eom, BIT_DRIVE, 0) + ca.if_else(r_ > CLOSURE_TOL, BIT_CLOSURE, 0)
    post = ca.Function(f"{name}_post", [x, r_, N0s, f0s, Nts, fts, lims], [tau, status])

    h = np.asarray(ca.diag(Hq)).ravel()[:nw]
    fast = _closed_form(nw, nx, nrow, h, f"{name}_closed1", False)
    fast2 = _closed_form(nw, nx, nrow, h, f"{name}_closed2", True)
    pick = _closed_pick(nw, nx, nrow, h, f"{name}_pick")

    # The MX graph that ties them: CasADi generates each piece and the qrqp solver. Three
    # switches in the generated C (Function.if_else evaluates one branch): eq. 54 alone in
    # closed form; else eq. 54 and the constraint that split violates most, or eq. 54 unmet
    # (_closed_pick); else eq. 54 and any one more constraint (_closed_form); only if none
    # verifies, qrqp, started from the previous call's multipliers (its starting active set).
    sm, um, udm = ca.MX.sym("s"), ca.MX.sym("u"), ca.MX.sym("udot")
    cm = ca.MX.sym("c_prev", nc)
    lm = ca.MX.sym("lam_prev", nx + nrow)
    (c_out, res_m, Am, lbam, ubam, lbxm, ubxm, N0m, f0m, Ntm, ftm, limm) = pre(sm, um, udm, cm)
    a_s, lba_s, uba_s = ca.MX.sym("a", Am.sparsity()), ca.MX.sym("lba", nrow), \
        ca.MX.sym("uba", nrow)
    lbx_s, ubx_s, l0_s = ca.MX.sym("lbx", nx), ca.MX.sym("ubx", nx), ca.MX.sym("lam0", nx + nrow)
    xf_s, lf_s = ca.MX.sym("x_fast", nx), ca.MX.sym("lam_fast", nx + nrow)
    br_in = [a_s, lba_s, uba_s, lbx_s, ubx_s, l0_s, xf_s, lf_s]
    sol = qp(h=Hq, g=gq, a=a_s, lba=lba_s, uba=uba_s, lbx=lbx_s, ubx=ubx_s,
             lam_x0=l0_s[:nx], lam_a0=l0_s[nx:])
    br_qp = ca.Function(f"{name}_qrqp", br_in,
                        [sol["x"], ca.vertcat(sol["lam_x"], sol["lam_a"])])
    br_pass = ca.Function(f"{name}_closed", br_in, [xf_s, lf_s])
    sw2 = ca.Function.if_else(f"{name}_switch2", br_pass, br_qp)
    ok2, x2, l2 = fast2(a_s, lba_s, lbx_s, ubx_s)
    br_2 = ca.Function(f"{name}_third", br_in,
                       sw2(ok2, a_s, lba_s, uba_s, lbx_s, ubx_s, l0_s, x2, l2))
    swp = ca.Function.if_else(f"{name}_switch_pick", br_pass, br_2)
    okp, xp, lp = pick(a_s, lba_s, lbx_s, ubx_s)
    br_p = ca.Function(f"{name}_second", br_in,
                       swp(okp, a_s, lba_s, uba_s, lbx_s, ubx_s, l0_s, xp, lp))
    sw1 = ca.Function.if_else(f"{name}_switch1", br_pass, br_p)
    ok_m, x_fast, lam_fast = fast(Am, lbam, lbxm, ubxm)
    x_m, lam_m = sw1(ok_m, Am, lbam, ubam, lbxm, ubxm, lm, x_fast, lam_fast)
    tau_m, st_m = post(x_m, res_m, N0m, f0m, Ntm, ftm, limm)
    fun = ca.Function(name, [sm, um, udm, cm, lm],
                      [tau_m, st_m, c_out, lam_m],
                      ["s", "u", "udot", "c_prev", "lam_prev"], ["tau", "status", "c", "lam"])
    lo, hi = model.kin.route(th)
    c_start = model.kin.assemble(lo, th)
    return TractionCode(fun, c_start, float(lo), float(hi), float(R.drive.speed),
                        newton_steps, pre, np.asarray(Hq), np.asarray(gq).ravel())


# ---- C output ------------------------------------------------------------------------------
def _c_array(values: np.ndarray) -> str:
    return "{" + ", ".join(f"{float(v):.17g}" for v in np.ravel(values)) + "}"


def _header_block(code: TractionCode, model: RoverModel) -> str:
    """Hand-written part of traction.h: sizes of the static work arrays, the start pose,
    the route, and the status bits."""
    f = code.function
    R = model.rover
    names = R.wheel_names
    lines = [
        "/* ---- rover_opt: the traction controller of rover "
        f"'{R.name}' on terrain '{model.terrain.name}' ----",
        " * int traction(const casadi_real** arg, casadi_real** res, casadi_int* iw,",
        " *              casadi_real* w, int mem);   returns 0, or non-zero if the QP failed",
        " * arg: s [m] (the reference wheel's path position), u [m/s], udot [m/s^2],",
        f" *      c_prev[{model.nc}] (previous pose), lam_prev[{code.n_lam}] (previous QP",
        " *      multipliers; zeros for a cold start)",
        f" * res: tau[{model.nw}] [N*m], status (an integer in a double), c[{model.nc}],"
        f" lam[{code.n_lam}]",
        f" * wheels (tau order): {', '.join(names)} (planar; tau of a wheel standing for n",
        " *   physical wheels is their sum)",
        f" * coordinates c: {', '.join(R.coordinate_names)} (m, then rad)",
        " * status: 0 feasible; else bits: wheel j (0-based, above order) lift-off 1<<3j,",
        " *   slip 1<<(3j+1), motor 1<<(3j+2); TRACTION_DRIVE eq. 54 unmet at the wanted",
        " *   udot; TRACTION_CLOSURE the Newton steps did not close the linkage;",
        " *   TRACTION_SOLVER the QP failed (set by the caller from the return code)",
        " * No heap: size static arrays with the macros below; mem is unused (pass 0). */",
        f"#define TRACTION_NW {model.nw}",
        f"#define TRACTION_NC {model.nc}",
        f"#define TRACTION_NLAM {code.n_lam}",
        f"#define TRACTION_NEWTON_STEPS {code.newton_steps}",
        f"#define TRACTION_SZ_ARG {f.sz_arg()}",
        f"#define TRACTION_SZ_RES {f.sz_res()}",
        f"#define TRACTION_SZ_IW {f.sz_iw()}",
        f"#define TRACTION_SZ_W {f.sz_w()}",
        f"#define TRACTION_DRIVE {BIT_DRIVE}",
        f"#define TRACTION_CLOSURE {BIT_CLOSURE}",
        f"#define TRACTION_SOLVER {BIT_SOLVER}",
        "#define TRACTION_LIFTOFF(j) (1 << (3 * (j)))",
        "#define TRACTION_SLIP(j) (1 << (3 * (j) + 1))",
        "#define TRACTION_MOTOR(j) (1 << (3 * (j) + 2))",
        f"/* The route of the reference wheel ({model.kin.position_name}), m, and the drive"
        " speed, m/s */",
        f"#define TRACTION_S_START {code.s_start:.17g}",
        f"#define TRACTION_S_END {code.s_end:.17g}",
        f"#define TRACTION_SPEED {code.speed:.17g}",
        "/* The assembled pose at TRACTION_S_START: the first call's c_prev */",
        f"static const casadi_real TRACTION_C_START[{model.nc}] = {_c_array(code.c_start)};",
        "/* The multipliers of a feasible state's active set (every slack at its bound): the",
        " * last start the caller tries when a warm and a cold start fail */",
        f"static const casadi_real TRACTION_LAM_SLACK[{code.n_lam}] = "
        f"{_c_array(code.lam_slack)};",
    ]
    return "\n".join(lines) + "\n"


HARNESS = r"""/* Hand-written harness of the generated traction controller (rover_opt codegen).
 *   ./harness            reads lines "s u udot" from stdin (route order), prints
 *                        "tau_1 ... tau_n status" per line (%.17g)
 *   ./harness --bench [N] [PASSES]  times N calls along the built-in route at the drive
 *                        speed (udot 0), PASSES times; prints the median, p99, p99.9 and
 *                        worst time per call, and the slowest state's fastest pass, us
 * Build: cc -O2 -o harness harness.c traction.c -lm
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <time.h>
#include "traction.h"

/* Static work arrays: no heap anywhere. */
static const casadi_real *arg[TRACTION_SZ_ARG];
static casadi_real *res[TRACTION_SZ_RES];
static casadi_int iw[TRACTION_SZ_IW > 0 ? TRACTION_SZ_IW : 1];
static casadi_real w[TRACTION_SZ_W > 0 ? TRACTION_SZ_W : 1];

/* The controller's state between calls: the pose and the QP multipliers (warm starts). */
static casadi_real c_state[TRACTION_NC];
static casadi_real lam_state[TRACTION_NLAM];

/* One control step: warm start; if qrqp fails, a cold start, then the slack active set;
 * if all fail, NaN torques and TRACTION_SOLVER, the pose kept. */
static int traction_step(double s, double u, double udot, double *tau) {
  static const casadi_real zeros[TRACTION_NLAM];
  const casadi_real *starts[3] = {lam_state, zeros, TRACTION_LAM_SLACK};
  casadi_real c_new[TRACTION_NC], lam_new[TRACTION_NLAM], status;
  int k, j;
  for (k = 0; k < 3; ++k) {
    arg[0] = &s; arg[1] = &u; arg[2] = &udot; arg[3] = c_state; arg[4] = starts[k];
    res[0] = tau; res[1] = &status; res[2] = c_new; res[3] = lam_new;
    if (traction(arg, res, iw, w, 0) == 0) {
      memcpy(c_state, c_new, sizeof c_state);
      memcpy(lam_state, lam_new, sizeof lam_state);
      return (int) status;
    }
  }
  for (j = 0; j < TRACTION_NW; ++j) tau[j] = NAN;
  memset(lam_state, 0, sizeof lam_state);
  return TRACTION_SOLVER;
}

static double now_us(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e6 + t.tv_nsec * 1e-3;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *) a, y = *(const double *) b;
  return (x > y) - (x < y);
}

#define MAX_TIMED 1000000
static double t[MAX_TIMED];  /* call times, us: static like everything else */

static int bench(long n, long passes) {
  double tau[TRACTION_NW];
  long i, p, m = 0;
  double worst_min = 0;
  long worst_i = 0;
  int st = 0;
  if (n * passes > MAX_TIMED) {
    fprintf(stderr, "harness: at most %d timed calls\n", MAX_TIMED);
    return 2;
  }
  for (p = 0; p < passes; ++p) {
    memcpy(c_state, TRACTION_C_START, sizeof c_state);
    memset(lam_state, 0, sizeof lam_state);
    for (i = 0; i < n; ++i) {
      double s = TRACTION_S_START + (TRACTION_S_END - TRACTION_S_START) * i / (n - 1);
      double t0 = now_us();
      st |= traction_step(s, TRACTION_SPEED, 0.0, tau);
      t[m++] = now_us() - t0;
    }
  }
  /* Each state's fastest pass, then the slowest state: the worst case of the code itself
   * (what the OS adds to a call hits one pass, not all of them). */
  for (i = 0; i < n; ++i) {
    double lo = t[i];
    for (p = 1; p < passes; ++p) lo = t[p * n + i] < lo ? t[p * n + i] : lo;
    if (lo > worst_min) { worst_min = lo; worst_i = i; }
  }
  qsort(t, m, sizeof(double), cmp);
  printf("calls %ld median_us %.3f p99_us %.3f p999_us %.3f worst_us %.3f "
         "worst_state_min_us %.3f worst_state %ld status_or %d\n", m, t[m / 2],
         t[(long) (0.99 * (m - 1))], t[(long) (0.999 * (m - 1))], t[m - 1], worst_min, worst_i,
         st);
  return 0;
}

int main(int argc, char **argv) {
  double s, u, udot, tau[TRACTION_NW];
  int j;
  if (argc > 1 && strcmp(argv[1], "--bench") == 0) {
    long n = argc > 2 ? atol(argv[2]) : 1000, passes = argc > 3 ? atol(argv[3]) : 20;
    if (n < 2 || passes < 1) { fprintf(stderr, "harness: --bench N PASSES, N >= 2\n"); return 2; }
    return bench(n, passes);
  }
  if (argc > 1) { fprintf(stderr, "usage: harness [--bench [N] [PASSES]] < states\n"); return 2; }
  memcpy(c_state, TRACTION_C_START, sizeof c_state);
  while (scanf("%lf %lf %lf", &s, &u, &udot) == 3) {
    int st = traction_step(s, u, udot, tau);
    for (j = 0; j < TRACTION_NW; ++j) printf("%.17g ", tau[j]);
    printf("%d\n", st);
  }
  return 0;
}
"""

README = """# The traction controller of rover '{rover}' on terrain '{terrain}' (rover_opt codegen)

Build (no other file, no library but libm):

    cc -O2 -o harness harness.c traction.c -lm

- `traction.c`, `traction.h`: generated by CasADi {casadi} from rover_opt's model; plain C,
  no heap (static work arrays of the sizes `TRACTION_SZ_*` in `traction.h`), no Python.
- `harness.c`: hand-written; keeps the pose and the QP multipliers between calls (warm start).
  `./harness < states` reads lines `s u udot` in route order and prints
  `tau_1 ... tau_{nw} status` per line (%.17g); `./harness --bench [N] [PASSES]` times N calls
  along the built-in route at the drive speed, PASSES times, and prints the median, p99,
  p99.9 and worst time per call and the slowest state's fastest pass (`worst_state_min_us`:
  the code's own worst case, without what the OS adds to single calls), in microseconds.

Inputs: `s` the reference wheel's path position ({pos}, m; the abscissa rover_opt's route and
`Kinematics.assemble` use), `u` the reference wheel centre's speed along its path (m/s), `udot`
the wanted acceleration (m/s^2). The first call starts from `TRACTION_C_START`, the pose
assembled at the route's start s = {s0:.6g} m; each call then takes {newton} Newton steps on the
closure from the previous pose, so successive calls must be close (the route's 1 mm spacing
converges to rounding; the status says when they did not).

Outputs: planar wheel torques in the order {wheels} (N*m; a planar wheel standing for n
physical wheels carries their sum) and `status`:

| status | meaning |
|---|---|
| 0 | feasible: every wheel in contact, within friction and within its motor line |
| bit 3j (`TRACTION_LIFTOFF(j)`) | wheel j (0-based, order above) lifts off: N_j < N_min |
| bit 3j+1 (`TRACTION_SLIP(j)`) | wheel j slips: f_j beyond mu*N_j |
| bit 3j+2 (`TRACTION_MOTOR(j)`) | wheel j's torque beyond its torque-speed line, or on it |
| | while eq. 54 is unmet (the torque needed exceeds the limit) |
| {drive} (`TRACTION_DRIVE`) | eq. 54 cannot be met at the wanted udot |
| {closure} (`TRACTION_CLOSURE`) | the Newton steps did not close the linkage (a jump in s) |
| {solver} (`TRACTION_SOLVER`) | the QP solver failed on every start; torques are NaN |

When infeasible, the torques are the least-violation compromise of rover_opt's QP (exact L1
penalties), as `TractionController.solve` reports them. See docs/model.md section 14.
"""


def generate_c(code: TractionCode, model: RoverModel, out_dir: str | Path) -> list[Path]:
    """Write ``traction.c``, ``traction.h``, ``harness.c`` and ``README.md`` into ``out_dir``.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cwd = os.getcwd()
    # CodeGenerator writes into the working directory; the file name carries no folder.
    opts = {"with_header": True, "casadi_int": "int", "casadi_real": "double", "main": False,
            "with_mem": False, "verbose": False}
    try:
        os.chdir(out)
        gen = ca.CodeGenerator("traction.c", opts)
        gen.add(code.function)
        gen.generate()
    finally:
        os.chdir(cwd)
    h = out / "traction.h"
    text = h.read_text()
    block = _header_block(code, model)
    # Appended inside the generated header's include guard / extern "C" block.
    marker = "#ifdef __cplusplus\n} /* extern \"C\" */"
    text = text.replace(marker, block + "\n" + marker) if marker in text else text + block
    h.write_text(text)
    (out / "harness.c").write_text(HARNESS)
    R = model.rover
    (out / "README.md").write_text(README.format(
        rover=R.name, terrain=model.terrain.name, casadi=ca.__version__, nw=model.nw,
        pos=model.kin.position_name, s0=code.s_start, newton=code.newton_steps,
        wheels=", ".join(R.wheel_names), drive=BIT_DRIVE, closure=BIT_CLOSURE,
        solver=BIT_SOLVER))
    return [out / n for n in ("traction.c", "traction.h", "harness.c", "README.md")]


def heap_calls(c_file: str | Path) -> list[str]:
    """Lines of a C file that call the heap (malloc, calloc, realloc, free)."""
    import re

    pat = re.compile(r"\b(malloc|calloc|realloc|free)\s*\(")
    return [ln for ln in Path(c_file).read_text().splitlines() if pat.search(ln)]


def compiler() -> str | None:
    """The C compiler on PATH (``$CC``, else cc), or None."""
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("cc")


def build_harness(out_dir: str | Path, cc: str | None = None, flags: tuple[str, ...] = ("-O2",)
                  ) -> tuple[Path, str]:
    """Compile ``harness`` in ``out_dir`` with the README's line plus ``-Wall``.

    Returns
    -------
    (Path, str)
        The executable and the compiler's warnings (empty if none).

    Raises
    ------
    RuntimeError
        With the compiler's message when it fails.
    """
    out = Path(out_dir)
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc) on PATH")
    cmd = [cc, *flags, "-Wall", "-o", "harness", "harness.c", "traction.c", "-lm"]
    p = subprocess.run(cmd, cwd=out, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{p.stderr.strip()[:2000]}")
    return out / "harness", p.stderr.strip()


def run_harness(exe: str | Path, states: np.ndarray, timeout: float = 120.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """Feed rows ``s u udot`` to the harness; returns the torques (n, nw) and the status
    codes (n,)."""
    text = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in np.atleast_2d(states))
    p = subprocess.run([str(exe)], input=text + "\n", capture_output=True, text=True,
                       timeout=timeout, check=True)
    rows = np.array([[float(v) for v in ln.split()] for ln in p.stdout.splitlines()])
    return rows[:, :-1], rows[:, -1].astype(np.int64)


def bench_harness(exe: str | Path, n: int = 1000, passes: int = 20) -> dict[str, float]:
    """``harness --bench``: per-call times along the built-in route, µs."""
    p = subprocess.run([str(exe), "--bench", str(n), str(passes)], capture_output=True,
                       text=True, check=True, timeout=600)
    words = p.stdout.split()
    return {words[k]: float(words[k + 1]) for k in range(0, len(words) - 1, 2)}


def python_reference(model: RoverModel, states: np.ndarray, mu: float | None = None,
                     N_min: float | None = None) -> tuple[np.ndarray, list]:
    """What the Python tool gives at states ``s u udot`` taken in route order: assembly
    marched from the route's start (``Kinematics.march`` with its warm starts), the terms,
    and ``TractionController.solve``. Returns torques (n, nw) and the TractionResults."""
    from rover_opt.rover.traction import TractionController

    th = model.theta0
    lo, _ = model.kin.route(th)
    xs = np.concatenate([[lo], np.asarray(states)[:, 0]])
    C = model.kin.march(xs, th)[1:]
    ctl = TractionController(model, mu=mu, N_min=N_min)
    res = [ctl.solve(model.evaluate(c, th), float(u), float(ud))
           for c, (_, u, ud) in zip(C, states, strict=True)]
    return np.array([r.tau for r in res]), res


def python_status(result, wheel_names: list[str]) -> int:
    """A TractionResult's violations as the C status's wheel bits (:data:`WHEEL_MASK`; the
    result does not say whether eq. 54 itself was unmet, so :data:`BIT_DRIVE` is left out:
    compare feasibility separately)."""
    st = 0
    for v in result.violations:
        st |= wheel_bit(wheel_names.index(v.wheel), v.kind)
    return st


def compare(tau_c: np.ndarray, tau_py: np.ndarray, floor: float = TAU_FLOOR) -> float:
    """Largest |τ_C − τ_py| / max(|τ_py|, floor) (relative, with an absolute floor, N·m)."""
    return float(np.max(np.abs(tau_c - tau_py) / np.maximum(np.abs(tau_py), floor)))


def self_check(model: RoverModel, exe: str | Path, n: int = 40, tol: float = 1e-8
               ) -> dict[str, float]:
    """Run the harness over ``n`` states of the reference route at the drive speed
    (u̇ = 0) and compare with the Python controller; raises RuntimeError on a mismatch."""
    th = model.theta0
    lo, hi = model.kin.route(th)
    xs = np.linspace(lo, hi, int(round((hi - lo) / 1e-3)) + 1)
    sel = xs[:: max(1, len(xs) // n)]
    # The harness needs close successive states: it gets every route state, the check uses
    # a sample.
    states = np.column_stack([xs, np.full(len(xs), model.rover.drive.speed),
                              np.zeros(len(xs))])
    tau_c, st_c = run_harness(exe, states)
    idx = np.searchsorted(xs, sel)
    tau_py, res = python_reference(model, states[idx])
    err = compare(tau_c[idx], tau_py)
    st_py = np.array([python_status(r, model.rover.wheel_names) for r in res])
    feas = np.array([r.feasible for r in res])
    bad = int(np.sum((st_py != (st_c[idx] & WHEEL_MASK)) | (feas != (st_c[idx] == 0))))
    if not err <= tol or bad:
        raise RuntimeError(f"the compiled controller differs from Python: torques {err:.2e} "
                           f"relative (tolerance {tol:g}), {bad} status codes differ")
    return {"states": len(idx), "max_rel_error": err}


def codegen_traction(model: RoverModel, out_dir: str | Path, newton_steps: int = NEWTON_STEPS,
                     mu: float | None = None, N_min: float | None = None) -> TractionCode:
    """Generate the controller for ``model`` and write its C, harness and README.

    Parameters
    ----------
    model : RoverModel
        The rover on its terrain.
    out_dir : str or Path
        Folder to write into (made if missing; files in it are replaced).
    newton_steps : int
        Newton steps per call.
    mu, N_min : float, optional
        Overrides of the description's friction coefficient and least normal force (N).

    Returns
    -------
    TractionCode
    """
    code = traction_function(model, newton_steps=newton_steps, mu=mu, N_min=N_min)
    files = generate_c(code, model, out_dir)
    heap = heap_calls(files[0])
    if heap:  # the static API must not touch the heap; a CasADi change would show here
        raise RuntimeError(f"generated code calls the heap: {heap[0].strip()}")
    return code
