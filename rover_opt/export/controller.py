"""The traction controller as one CasADi function, the input of its C (docs/model.md §14).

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
   conditions hold (:mod:`~rover_opt.export.qp_closed`, NOTES_qp.md); elsewhere by CasADi's
   ``qrqp`` (an active-set solver whose C CasADi generates; qpOASES's cannot be generated);
4. the same infeasibility report as ``TractionController.solve``, as a bit mask.

:func:`rover_opt.export.codegen.codegen_traction` writes that function as C;
:mod:`rover_opt.export.harness` builds, runs and checks it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rover_opt.export.qp_closed import closed_form, closed_pick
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
    """The status bit of one wheel's violation.

    Parameters
    ----------
    j : int
        The wheel, 0-based in the description's order.
    kind : str
        One of :data:`KINDS`.

    Returns
    -------
    int
        ``1 << (3·j + KINDS.index(kind))``.
    """
    return 1 << (3 * j + KINDS.index(kind))


def decode_status(status: int, wheel_names: list[str]) -> set[tuple[str, str]]:
    """The violations a status mask names.

    Parameters
    ----------
    status : int
        The controller's status (bits of :func:`wheel_bit` and the global ``BIT_*``).
    wheel_names : list of str
        The planar wheels, in the description's order.

    Returns
    -------
    set of (str, str)
        (wheel, kind) per wheel bit; ('*', 'drive'|'closure'|'solver') per global bit.
    """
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
        no closed form of :func:`~rover_opt.export.qp_closed.closed_form` holds).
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
    fast = closed_form(nw, nx, nrow, h, f"{name}_closed1", False)
    fast2 = closed_form(nw, nx, nrow, h, f"{name}_closed2", True)
    pick = closed_pick(nw, nx, nrow, h, f"{name}_pick")

    # The MX graph that ties them: CasADi generates each piece and the qrqp solver. Three
    # switches in the generated C (Function.if_else evaluates one branch): eq. 54 alone in
    # closed form; else eq. 54 and the constraint that split violates most, or eq. 54 unmet
    # (closed_pick); else eq. 54 and any one more constraint (closed_form); only if none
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

