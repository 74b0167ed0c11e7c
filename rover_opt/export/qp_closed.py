"""The eq. 69 QP of the traction controller in closed form at guessed active sets
(NOTES_qp.md, docs/model.md §14).

:func:`closed_form` and :func:`closed_pick` build CasADi functions
``(A, lba, lbx, ubx) -> ok, x, lam`` that solve the QP of ``traction.py`` (the copper loss
with the L1-slack rows) exactly where a guessed active set passes the KKT conditions, so
that :func:`rover_opt.export.controller.traction_function` calls the qrqp solver only where
none does. Rows of ``A``: eq. 54 first, then 3·nw ground-force rows; columns: the nw
torques, eq. 54's slack pair, then one slack per row.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rover_opt.rover.traction import PENALTY


def _saturated(At: ca.SX, lba: ca.SX, lbx: ca.SX, ubx: ca.SX, hinv: ca.DM, nx: int,
               nrow: int, ok_out: ca.SX, x_out: ca.SX, lam_out: ca.SX
               ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The guesses for states where eq. 54 cannot be met (:func:`closed_form`), taken where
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


def closed_form(nw: int, nx: int, nrow: int, h: np.ndarray, name: str, extra: bool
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
    next call's warm start should it reach qrqp.

    Parameters
    ----------
    nw : int
        Planar wheels (the torque variables, N·m).
    nx, nrow : int
        The QP's variables and rows (``4·nw + 2`` and ``1 + 3·nw``).
    h : ndarray (nw,)
        The Hessian's torque diagonal, 2·c/n_j (the copper loss c·τ_j²/n_j, W/(N·m)²).
    name : str
        The CasADi function's name (and of its generated C).
    extra : bool
        Also the guesses of eq. 54 with one more constraint and of eq. 54 unmet (False:
        eq. 54 alone).

    Returns
    -------
    casadi.Function
        ``ok`` 1 where a guess passed, ``x`` (nx,) the QP's solution there, ``lam``
        (nx + nrow,) its multipliers ``[λ_x, λ_a]``.
    """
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


def closed_pick(nw: int, nx: int, nrow: int, h: np.ndarray, name: str) -> ca.Function:
    """``(A, lba, lbx, ubx) -> ok, x, lam``: the guess of eq. 54 plus the one constraint that
    eq. 54's least-loss split τ₁ = κ·H⁻¹E violates most, verified as in
    :func:`closed_form` (same KKT checks, no tolerance).

    If the optimum holds eq. 54 and one more constraint k with y_k > 0, τ₁ violates k (were
    τ₁ feasible for k, it would minimise the loss under eq. 54 and k). So this one guess,
    a tenth of the code of all of them, finds most such states; where it does not, the
    full set of :func:`closed_form` follows. The two guesses for eq. 54 unmet follow
    here too (:func:`_saturated`).

    Parameters
    ----------
    nw : int
        Planar wheels (the torque variables, N·m).
    nx, nrow : int
        The QP's variables and rows (``4·nw + 2`` and ``1 + 3·nw``).
    h : ndarray (nw,)
        The Hessian's torque diagonal, 2·c/n_j (the copper loss c·τ_j²/n_j, W/(N·m)²).
    name : str
        The CasADi function's name (and of its generated C).

    Returns
    -------
    casadi.Function
        As :func:`closed_form`'s.
    """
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

