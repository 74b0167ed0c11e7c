"""The NLP's starting point: the initial design run through the simulator (Newton assembly,
numeric rates and traction-QP torques at every node)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rover_opt.analysis.friction import FrictionSolver
from rover_opt.design.checks import ReferencePose, reference_pose
from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.joints import route_joint_forces
from rover_opt.rover.power import motor_power
from rover_opt.rover.traction import TractionController, TractionResult

if TYPE_CHECKING:
    import casadi as ca

    from rover_opt.design.limits import Limits
    from rover_opt.design.nlp.node import NodeLayout
    from rover_opt.design.nlp.space import DesignSpace
    from rover_opt.rover.dynamics import RoverModel


@dataclass(frozen=True)
class WarmStart:
    """The initial design along the route nodes.

    Attributes
    ----------
    C : ndarray (n, nc)
        Assembled coordinates.
    G, H : ndarray (nc, n)
        dc/dσ and d²c/dσ².
    Gn : ndarray (nc, n·nw)
        Rates for the virtual normal speeds, node after node.
    traction : list of TractionResult
        Least-loss torques at each node (with the NLP's limits), or equal torques when the
        limits say ``torques: equal``.
    pose : ReferencePose
        Branch and extreme wheels at the first node: what the geometric checks hold.
    mu : float
        The rover's friction coefficient (the friction rows' fixed value).
    mu_required : float
        The largest μ_req over the nodes in the limits' torque mode (the start of a free μ).
    """

    C: np.ndarray
    G: np.ndarray
    H: np.ndarray
    Gn: np.ndarray
    traction: list[TractionResult]
    pose: ReferencePose
    mu: float
    mu_required: float

    @classmethod
    def from_simulator(cls, model: RoverModel, theta: np.ndarray, xs: np.ndarray,
                       speed: float, limits: Limits) -> WarmStart:
        C = model.kin.march(xs, theta)
        r = model.rates.map(len(C))(c=C.T, theta=theta)
        T = model.evaluate_route(C, theta)

        tc = TractionController(model, mu=limits.mu, N_min=limits.N_min)
        pick = tc.equal if limits.torques == "equal" else tc.solve
        traction = [pick(T.at(i), speed) for i in range(len(C))]
        opt, eq, _, _ = FrictionSolver(model, limits.N_min).route(T, speed)
        need = float(np.max(eq if limits.torques == "equal" else opt))
        return cls(C, np.asarray(r["G"]), np.asarray(r["H"]), np.asarray(r["Gn"]), traction,
                   reference_pose(model, C[0], theta), float(limits.mu),
                   need if np.isfinite(need) else float(limits.mu))

    def pin_forces(self, model: RoverModel, theta: np.ndarray, speed: float) -> np.ndarray:
        """(n, 2·pins): every node's pin forces over the rover's weight at the start's torques
        (:func:`~rover_opt.rover.joints.joint_forces`)."""
        T = model.evaluate_route(self.C, theta)
        weight = float(model.cg(c=self.C[0], theta=theta)["mass"]) * GRAVITY
        tau = np.array([tr.tau for tr in self.traction])
        forces = route_joint_forces(model, self.C, theta, T, np.full(len(self.C), speed),
                                    tau)[0]
        return np.array([np.concatenate([jf.forces[p.name] for p in jf.pins])
                         for jf in forces]) / weight

    def vector(self, model: RoverModel, space: DesignSpace, layout: NodeLayout,
               speed: float, multipliers: ca.Function | None = None,
               tau: np.ndarray | None = None) -> np.ndarray:
        """The decision vector [x_0 … x_{n−1}, T_peak] of this start (a free profile starts
        constant at ``speed``, m/s: the speed the torques were chosen for); ``multipliers``
        (:class:`~.node.NodeModel`'s) gives the nodes' λ; ``tau`` (n, nw), N·m, replaces the
        traction QP's torques (on soil: §18.2's controller's)."""
        n, L = len(self.C), layout
        unk, nw = model.kin.unknown, model.nw
        cg = np.asarray(model.cg.map(n)(c=self.C.T, theta=space.theta_init)["cg"])
        X = np.zeros((layout.size, n))
        X[L["cp"]] = self.C[:, unk].T
        X[L["Gp"]] = self.G[unk, :]
        X[L["Hp"]] = self.H[unk, :]
        X[L["tau"]] = (np.array([r.tau for r in self.traction]) if tau is None
                       else np.asarray(tau, float)).T
        if L["F"].stop > L["F"].start:  # the pins' forces over the weight (stress rows)
            X[L["F"]] = self.pin_forces(model, space.theta_init, speed).T
        if L["brake"].stop > L["brake"].start:  # the braking power, max(−P_j, 0)
            E = model.evaluate_route(self.C, space.theta_init).E
            P = motor_power(model.rover, X[L["tau"]].T, E * speed,
                            np.asarray(model.counts, float), smooth=False)
            X[L["brake"]] = np.maximum(-P, 0.0).T
        if layout.ground == "Gnp":
            for i in range(n):
                X[L["Gnp"], i] = self.Gn[unk, i * nw:(i + 1) * nw].ravel(order="F")
        else:
            X[L["lam"]] = np.asarray(multipliers.map(n)(
                cp=X[L["cp"]], Gp=X[L["Gp"]], Hp=X[L["Hp"]], tau=X[L["tau"]], u2=speed**2,
                du2=0.0, s=self.C[:, model.kin.ref][None, :], theta=space.theta_init)["lam"])
        X[L["d"]] = space.d_init()[:, None]
        X[L["a"]] = cg[:, :1]
        X[L["b"]] = cg[:, -1:]
        X[L["mu"]] = self.mu
        if layout.free_speed:
            X[L["u2"]] = speed**2
            X[L["du2"]] = 0.0
        peak = np.abs(X[L["tau"]] / model.counts[:, None]).max()
        return np.concatenate([X.ravel(order="F"), [peak]])
