"""The side-slope check in MuJoCo (docs/model.md §19.2): the exported rover, its root made free
(the export moves it in the vertical plane only), standing braked on a flat plane while
gravity turns sideways to α; it has tipped when it rolls more than ``ROLL_TIPPED``."""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

from rover_opt.export.mjcf import MujocoExport, export_mujoco
from rover_opt.export.mujoco_rig import BRAKE, Rig, import_mujoco
from rover_opt.ground.terrain import FLAT
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.dynamics import RoverModel

ROLL_TIPPED = 5.0  # deg


def free_root(xml: str) -> str:
    """The export's root joints (slides along x and z, pitch) replaced by a free joint."""
    xml, n = re.subn(r'<joint name="root_x"[^>]*/>', '<freejoint name="root" />', xml)
    xml, m = re.subn(r'<joint name="root_(z|pitch)"[^>]*/>', "", xml)
    if (n, m) != (1, 2):
        raise RuntimeError("the export's root joints were not found")
    return xml


def tilt_model(rover: RoverDescription, mu: float = 2.0) -> tuple[RoverModel, MujocoExport]:
    """The rover on flat ground and its export with a free root (friction ``mu``: with 2 it
    cannot slide below 63°)."""
    model = RoverModel(rover, FLAT)
    ex = export_mujoco(model, mu=mu)
    return model, dataclasses.replace(ex, xml=free_root(ex.xml))


def tipped(model: RoverModel, ex: MujocoExport, alpha_deg: float, lock: bool,
           settle: float = 0.5, ramp: float = 1.5, hold: float = 1.0, mj: Any = None) -> bool:
    """Whether the rover tips over when gravity turns, over ``ramp`` s after ``settle`` s,
    to ``alpha_deg`` sideways (the right side lower) and holds ``hold`` s; with ``lock``
    every hinge but the wheels' is held at its start angle."""
    mj = mj or import_mujoco()
    rig = Rig(mj, model, ex)
    m, d = rig.m, rig.d
    if lock:
        spin = {w.joint for w in ex.wheels}
        for i in range(m.njnt):
            if m.jnt_type[i] == mj.mjtJoint.mjJNT_HINGE and \
                    mj.mj_id2name(m, mj.mjtObj.mjOBJ_JOINT, i) not in spin:
                q = d.qpos[m.jnt_qposadr[i]]
                m.jnt_limited[i] = 1
                m.jnt_range[i] = [q - 1e-4, q + 1e-4]
    a_end = math.radians(alpha_deg)
    dt = m.opt.timestep
    for k in range(int((settle + ramp + hold) / dt)):
        a = a_end * min(max((k * dt - settle) / ramp, 0.0), 1.0)
        # MuJoCo's z is up and +y the rover's left: the right side lower.
        m.opt.gravity[:] = [0.0, -9.81 * math.sin(a), -9.81 * math.cos(a)]
        rig.command(-BRAKE * d.qvel[rig.spin_v])
        mj.mj_step(m, d)
    q = d.qpos[3:7]
    return abs(math.degrees(2 * math.atan2(q[1], q[0]))) > ROLL_TIPPED


def tip_angle(model: RoverModel, ex: MujocoExport, lock: bool, lo: float = 20.0,
              hi: float = 70.0, tol: float = 0.25) -> float:
    """The side slope (deg) at which the rover tips, bisected to ``tol``."""
    mj = import_mujoco()
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if tipped(model, ex, mid, lock, mj=mj):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


__all__ = ["ROLL_TIPPED", "free_root", "tilt_model", "tip_angle", "tipped"]
