"""The generated traction controller compiled and run (docs/model.md §14).

:func:`build_harness` compiles the folder that :func:`rover_opt.export.codegen.codegen_traction`
wrote (``harness.c`` and ``traction.c``, the README's build line), :func:`run_harness` and
:func:`bench_harness` drive the executable, and :func:`self_check` compares its torques and
status codes with the Python controller (``Kinematics.march``, ``RoverModel.evaluate``,
``TractionController.solve``) along the reference route.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from rover_opt.export.controller import WHEEL_MASK, wheel_bit
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.traction import TractionController, TractionResult

#: Absolute floor of the torque comparison, N·m: |Δτ| ≤ tol·max(|τ|, TAU_FLOOR). qrqp and
#: qpOASES stop at their own tolerances; torques near zero then differ by ~1e-11 N·m.
TAU_FLOOR = 1e-3


def compiler() -> str | None:
    """The C compiler to build the harness with.

    Returns
    -------
    str or None
        The path of ``$CC`` (else ``cc``) on PATH, or None when there is none.
    """
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("cc")


def build_harness(out_dir: str | Path, cc: str | None = None, flags: tuple[str, ...] = ("-O2",)
                  ) -> tuple[Path, str]:
    """Compile ``harness`` in ``out_dir`` with the README's line plus ``-Wall``.

    Parameters
    ----------
    out_dir : str or Path
        The folder with ``harness.c``, ``traction.c`` and ``traction.h``.
    cc : str, optional
        The compiler (default: :func:`compiler`).
    flags : tuple of str
        Flags before ``-Wall``.

    Returns
    -------
    (Path, str)
        The executable and the compiler's warnings (empty if none).

    Raises
    ------
    RuntimeError
        With the compiler's message when it fails, or when there is no compiler.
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
    """Feed states to the harness, in route order (it warm-starts each from the last).

    Parameters
    ----------
    exe : str or Path
        The executable of :func:`build_harness`.
    states : ndarray (n, 3)
        Rows ``s u udot``: path position (m), speed (m/s), acceleration (m/s²).
    timeout : float
        Seconds before the run is abandoned (``subprocess.TimeoutExpired``).

    Returns
    -------
    tau : ndarray (n, nw)
        Planar torques, N·m.
    status : ndarray (n,) of int64
        The status codes.
    """
    text = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in np.atleast_2d(states))
    p = subprocess.run([str(exe)], input=text + "\n", capture_output=True, text=True,
                       timeout=timeout, check=True)
    rows = np.array([[float(v) for v in ln.split()] for ln in p.stdout.splitlines()])
    return rows[:, :-1], rows[:, -1].astype(np.int64)


def bench_harness(exe: str | Path, n: int = 1000, passes: int = 20) -> dict[str, float]:
    """Time the harness along its built-in route (``harness --bench N PASSES``).

    Parameters
    ----------
    exe : str or Path
        The executable of :func:`build_harness`.
    n : int
        Calls per pass, evenly along the route (at least 2).
    passes : int
        Passes over the route.

    Returns
    -------
    dict
        The harness's report: ``calls``, ``median_us``, ``p99_us``, ``p999_us``,
        ``worst_us``, ``worst_state_min_us`` (µs per call), ``worst_state`` (its index) and
        ``status_or`` (every status OR-ed).
    """
    p = subprocess.run([str(exe), "--bench", str(n), str(passes)], capture_output=True,
                       text=True, check=True, timeout=600)
    words = p.stdout.split()
    return {words[k]: float(words[k + 1]) for k in range(0, len(words) - 1, 2)}


def python_reference(model: RoverModel, states: np.ndarray, mu: float | None = None,
                     N_min: float | None = None) -> tuple[np.ndarray, list[TractionResult]]:
    """What the Python tool gives at states taken in route order: assembly marched from the
    route's start (``Kinematics.march`` with its warm starts), the terms, and
    ``TractionController.solve``.

    Parameters
    ----------
    model : RoverModel
        The rover on its terrain (at its description's parameters).
    states : ndarray (n, 3)
        Rows ``s u udot`` (m, m/s, m/s²), ``s`` increasing.
    mu, N_min : float, optional
        Overrides of the friction coefficient and the least normal force (N).

    Returns
    -------
    tau : ndarray (n, nw)
        Planar torques, N·m.
    results : list of TractionResult
        The controller's answers.
    """
    th = model.theta0
    lo, _ = model.kin.route(th)
    xs = np.concatenate([[lo], np.asarray(states)[:, 0]])
    C = model.kin.march(xs, th)[1:]
    ctl = TractionController(model, mu=mu, N_min=N_min)
    res = [ctl.solve(model.evaluate(c, th), float(u), float(ud))
           for c, (_, u, ud) in zip(C, states, strict=True)]
    return np.array([r.tau for r in res]), res


def python_status(result: TractionResult, wheel_names: list[str]) -> int:
    """A TractionResult's violations as the C status's wheel bits.

    Only the bits of :data:`~rover_opt.export.controller.WHEEL_MASK`: the result does not say
    whether eq. 54 itself was unmet, so ``BIT_DRIVE`` is left out (compare feasibility
    separately).

    Parameters
    ----------
    result : TractionResult
        From ``TractionController.solve``.
    wheel_names : list of str
        The planar wheels, in the description's order.

    Returns
    -------
    int
    """
    st = 0
    for v in result.violations:
        st |= wheel_bit(wheel_names.index(v.wheel), v.kind)
    return st


def compare(tau_c: np.ndarray, tau_py: np.ndarray, floor: float = TAU_FLOOR) -> float:
    """The largest relative torque difference, with an absolute floor.

    Parameters
    ----------
    tau_c, tau_py : ndarray
        Torques of the C and the Python controller, N·m (same shape).
    floor : float
        N·m below which a difference counts as absolute.

    Returns
    -------
    float
        max |τ_C − τ_py| / max(|τ_py|, floor).
    """
    return float(np.max(np.abs(tau_c - tau_py) / np.maximum(np.abs(tau_py), floor)))


def self_check(model: RoverModel, exe: str | Path, n: int = 40, tol: float = 1e-8
               ) -> dict[str, float]:
    """Run the harness along the reference route at the drive speed (u̇ = 0) and compare
    with the Python controller.

    Parameters
    ----------
    model : RoverModel
        The rover the harness was generated for.
    exe : str or Path
        The executable of :func:`build_harness`.
    n : int
        About how many states to compare (the harness runs every 1 mm state).
    tol : float
        Largest relative torque difference (:func:`compare`).

    Returns
    -------
    dict
        ``states`` (compared) and ``max_rel_error``.

    Raises
    ------
    RuntimeError
        When the torques differ by more than ``tol`` or any status code differs.
    """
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
