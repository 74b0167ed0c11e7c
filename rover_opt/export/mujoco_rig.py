"""An exported rover loaded in MuJoCo: what the validation run reads and commands
(docs/model.md §13).

:func:`import_mujoco` (of :mod:`~rover_opt.export.mujoco_import`) imports the optional
``mujoco`` package with a one-line error when it is missing; :class:`Rig` loads a
:class:`~rover_opt.export.mjcf.MujocoExport`, places each wheel's contact plane, and reads
every physical wheel's normal force and slip, the reference wheel's speed, and sets the motor
commands for wanted torques.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rover_opt.export.mjcf import MujocoExport
from rover_opt.export.mjcf_ground import plane_pose
from rover_opt.export.mujoco_import import import_mujoco
from rover_opt.rover.dynamics import RoverModel

__all__ = ["BRAKE", "SETTLE_TIME", "Rig", "import_mujoco"]

SETTLE_TIME = 1.0        # s at rest before driving; loads averaged over its last fifth
BRAKE = 2.0              # N·m·s/rad: wheel damping while settling


class Rig:
    """An exported model loaded in MuJoCo with what the validation reads and commands:
    per physical wheel its normal force and slip, the reference wheel's speed, and motor
    commands for wanted torques (within the torque–speed limit).

    Parameters
    ----------
    mujoco : module
        The ``mujoco`` package (:func:`import_mujoco`).
    model : RoverModel
        The rover that was exported.
    ex : MujocoExport
        Its export (:func:`rover_opt.export.mjcf.export_mujoco`).
    """

    def __init__(self, mujoco: Any, model: RoverModel, ex: MujocoExport) -> None:
        self.mj, self.ex, self.rover = mujoco, ex, model.rover
        m = self.m = mujoco.MjModel.from_xml_string(ex.xml)
        self.d = mujoco.MjData(m)
        J = mujoco.mjtObj.mjOBJ_JOINT
        names = [mujoco.mj_id2name(m, J, i) for i in range(m.njnt)]
        self.qadr = {n: int(m.jnt_qposadr[i]) for i, n in enumerate(names)}
        self.vadr = {n: int(m.jnt_dofadr[i]) for i, n in enumerate(names)}
        self.body_w = [int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, w.body))
                       for w in ex.wheels]
        self.spin_v = np.array([self.vadr[w.joint] for w in ex.wheels])
        self.ref_k = [k for k, w in enumerate(ex.wheels) if w.planar == self.rover.reference_wheel]
        self.counts = np.array([w.count for w in ex.wheels], dtype=float)
        self.windex = np.array([w.index for w in ex.wheels])
        self.nwp = len(ex.wheels)
        self.site_ids = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i): i
                         for i in range(m.nsite)}
        self.geom_to_wheel = np.full(m.ngeom, -1)
        for k, w in enumerate(ex.wheels):
            self.geom_to_wheel[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, w.geom)] = k
        self._xpos = np.zeros((self.nwp, 3))
        self._vel = np.zeros((self.nwp, 6))
        self.planes = ex.contact == "planes"
        if self.planes:
            self.mocap = np.array([int(m.body_mocapid[mujoco.mj_name2id(
                m, mujoco.mjtObj.mjOBJ_BODY, f"contact_{w.body}")]) for w in ex.wheels])
        self._hint: np.ndarray | None = None
        #: Path parameter of every wheel's nearest point on the planar path (m), as of the
        #: last :meth:`locate`.
        self.wheel_s = np.zeros(self.nwp)
        mujoco.mj_forward(m, self.d)
        self.lateral = self.d.xpos[self.body_w][:, 1].copy()
        self.locate()
        mujoco.mj_forward(m, self.d)

    def locate(self) -> None:
        """Find every wheel on the planar path (:attr:`wheel_s`, the point nearest to its
        centre) and, with contact planes, put each wheel's plane tangent to the planar
        model's ground there (the wheel then meets the rounded ground as the planar wheel
        does: at depth −(c − O)·n̂ below the path)."""
        c = self.d.xpos[self.body_w][:, [0, 2]]
        s, g, nrm, self._hint = self.ex.path.project(c, self._hint)
        self.wheel_s = s
        if not self.planes:
            return
        pos, quat = plane_pose(g, nrm, self.lateral)
        self.d.mocap_pos[self.mocap] = pos
        self.d.mocap_quat[self.mocap] = quat

    def step(self, n: int = 1, place: bool = True) -> None:
        """Advance ``n`` MuJoCo steps, the contact planes placed before them (within 1 ms
        of travel a plane's tangent point moves by 0.2 mm at 0.2 m/s: the depth it gives
        differs from the curved ground's by < 1 µm at the step's 0.1 m corner).

        Parameters
        ----------
        n : int
            MuJoCo steps.
        place : bool
            Place the planes first (False: the caller just did, :meth:`locate`).
        """
        if self.planes and place:
            self.locate()
        self.mj.mj_step(self.m, self.d, n)

    def _wheel_velocities(self) -> None:
        """Read every wheel body's velocity and position (for :meth:`wheel_contacts`)."""
        for i in range(self.nwp):
            self.mj.mj_objectVelocity(self.m, self.d, self.mj.mjtObj.mjOBJ_BODY, self.body_w[i],
                                      self._vel[i], 0)
            self._xpos[i] = self.d.xpos[self.body_w[i]]

    def wheel_contacts(self, fresh: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The contact state of every physical wheel.

        Parameters
        ----------
        fresh : bool
            Read the wheel velocities (False: reuse those :meth:`ref_speed` read at this
            state).

        Returns
        -------
        N : ndarray (physical wheels,)
            Normal force, N.
        slip : ndarray (physical wheels,)
            The largest contact-point slip speed, m/s.
        """
        d, nwp = self.d, self.nwp
        N, slip = np.zeros(nwp), np.zeros(nwp)
        nc = d.ncon
        if nc == 0:
            return N, slip
        con = d.contact
        g = con.geom[:nc]
        k = np.maximum(self.geom_to_wheel[g[:, 0]], self.geom_to_wheel[g[:, 1]])
        ok = k >= 0
        k = k[ok]
        # Elliptic cones: a contact's first constraint row is its normal force.
        np.add.at(N, k, d.efc_force[con.efc_address[:nc][ok]])
        if fresh:
            self._wheel_velocities()
        r = con.pos[:nc][ok] - self._xpos[k]
        v = self._vel[k, 3:] + np.cross(self._vel[k, :3], r)
        n = con.frame[:nc][ok][:, :3]
        vt = v - np.sum(v * n, axis=1)[:, None] * n
        np.maximum.at(slip, k, np.linalg.norm(vt, axis=1))
        return N, slip

    def ref_speed(self) -> float:
        """The speed of the reference wheel's centre (mean of its physical wheels).

        Reads every wheel's velocity, which :meth:`wheel_contacts` may then reuse.

        Returns
        -------
        float
            m/s, signed by the direction along x.
        """
        self._wheel_velocities()
        v = self._vel[self.ref_k, 3:]
        return float(np.mean(np.copysign(np.linalg.norm(v, axis=1), v[:, 0])))

    def torque_limit(self) -> np.ndarray:
        """Each physical wheel's torque limit now, N·m: τ_stall·(1 − |ω|/ω0), symmetric as
        the planar model's eq. 68 (a DC motor could brake harder against its spin; the plan
        and the QP never ask it to, and the speed loop's anti-windup uses the same bound)."""
        mo = self.rover.motors
        om = self.d.qvel[self.spin_v]
        return mo.stall_torque * np.maximum(0.0, 1 - np.abs(om) / mo.no_load_speed)

    def command(self, tau_phys: np.ndarray) -> None:
        """Set the motor commands for wanted torques, clipped to the torque–speed limit
        τ_stall·(1 − |ω|/ω0).

        Parameters
        ----------
        tau_phys : ndarray (physical wheels,)
            Torque per physical wheel, N·m.
        """
        mo = self.rover.motors
        om = self.d.qvel[self.spin_v]
        lim = self.torque_limit()
        tau_phys = np.clip(tau_phys, -lim, lim)
        self.d.ctrl[:] = np.clip(tau_phys / mo.stall_torque + om / mo.no_load_speed, -1.0, 1.0)

    def settle(self, duration: float = SETTLE_TIME) -> np.ndarray:
        """Stand still with the wheels braked.

        Parameters
        ----------
        duration : float
            Simulated time, s.

        Returns
        -------
        ndarray (physical wheels,)
            Normal force per physical wheel averaged over the last fifth, N.
        """
        m, d = self.m, self.d
        n = int(round(duration / m.opt.timestep))
        loads = []
        for k in range(n):
            self.command(-BRAKE * d.qvel[self.spin_v])
            self.step()
            if k >= 0.8 * n:
                loads.append(self.wheel_contacts()[0])
        return np.mean(loads, axis=0)

    def planar_statics(self, model: RoverModel, theta: np.ndarray) -> np.ndarray:
        """The planar normal forces at the start pose at rest.

        Parameters
        ----------
        model : RoverModel
        theta : ndarray
            Parameter values.

        Returns
        -------
        ndarray (physical wheels,)
            Per physical wheel (a pair's planar load split evenly), N.
        """
        return model.evaluate(self.ex.c_start, theta).Nx0[self.windex] / self.counts

