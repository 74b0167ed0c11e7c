"""Animations of a crossing as GIF (matplotlib and pillow).

- a rover description (or a study's run folder: its optimized ``design.yaml``): the planar
  model driven over the route at its drive speed;
- a ``validate-mujoco`` run folder: the MuJoCo run (its recorded poses, left side and middle)
  drawn over the planar poses at the same arc length; with ``render=True`` the MuJoCo model
  itself rendered off-screen (needs headless OpenGL, e.g. EGL).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from rover_opt.analysis.simulate import build_route  # noqa: E402
from rover_opt.core.config import read_yaml  # noqa: E402
from rover_opt.core.errors import ArgumentError, ConfigError, UsageError  # noqa: E402
from rover_opt.export.gif import (  # noqa: E402, F401  (GIF_WIDTH_PX, _springs: for tests)
    GIF_COLOURS,
    GIF_WIDTH_PX,
    MAX_FRAMES,
    _draw_frames,
    _links,
    _save_gif,
    _springs,
    _thin,
)
from rover_opt.export.mujoco_rig import import_mujoco  # noqa: E402
from rover_opt.export.mujoco_run import planar_frames  # noqa: E402
from rover_opt.rover.dynamics import RoverModel  # noqa: E402
from rover_opt.rover.rover_file import load_rover  # noqa: E402

MUJOCO_FPS = 12.0  # a validate-mujoco run's frames are thinned to this rate


FRAME_KEYS = ("t", "sigma", "qpos", "sites", "site_names", "planar_points", "planar_pos",
              "radius", "ground_x", "ground_y")


def load_frames(folder: str | Path) -> dict:
    """The poses a ``validate-mujoco`` run recorded (``frames.npz``), checked: every array
    there, of matching lengths, finite, with times increasing.

    Parameters
    ----------
    folder : str or Path
        The run folder.

    Returns
    -------
    dict
        Array name (:data:`FRAME_KEYS`) → array.

    Raises
    ------
    ConfigError
        Naming the file and the array, for a file that is missing, not an archive of arrays,
        or inconsistent.
    """
    path = Path(folder) / "frames.npz"
    src = str(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            fr = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise ConfigError(src, "<file>", "missing: not a validate-mujoco run folder") from None
    except Exception as e:  # truncated, not a zip (BadZipFile), pickled objects, empty
        raise ConfigError(src, "<file>", f"cannot be read as the run's frames "
                          f"({type(e).__name__}); rerun validate-mujoco") from None
    for k in FRAME_KEYS:
        if k not in fr:
            raise ConfigError(src, k, "missing from the run's frames; rerun validate-mujoco")
    n = len(fr["t"])
    if n < 1:
        raise ConfigError(src, "t", "no frames recorded")
    for k in ("sigma", "qpos", "sites", "planar_pos"):
        if len(fr[k]) != n:
            raise ConfigError(src, k, f"has {len(fr[k])} frames, t has {n}")
    if fr["qpos"].ndim != 2 or fr["sites"].ndim != 3 or fr["planar_pos"].ndim != 3:
        raise ConfigError(src, "qpos", "poses are not arrays of frames")
    if fr["sites"].shape[1:] != (len(fr["site_names"]), 2) or \
            fr["planar_pos"].shape[1:] != (len(fr["planar_points"]), 2):
        raise ConfigError(src, "sites", "positions do not match the names recorded")
    if len(fr["ground_x"]) != len(fr["ground_y"]) or len(fr["ground_x"]) < 2:
        raise ConfigError(src, "ground_x", "the ground polyline is not two matching arrays")
    for k in ("t", "sigma", "qpos", "sites", "planar_pos", "radius", "ground_x", "ground_y"):
        a = fr[k]
        if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
            raise ConfigError(src, k, "must hold finite numbers")
    if n > 1 and not np.all(np.diff(fr["t"]) > 0):
        raise ConfigError(src, "t", "times must increase")
    if not float(fr["radius"]) > 0:
        raise ConfigError(src, "radius", "must be > 0")
    return fr


def _planar_layer(model: RoverModel, th: np.ndarray, rt: Any, sigmas: np.ndarray, color: str,
                  label: str) -> tuple[dict, dict]:
    """The drawing layer of the planar model on its route ``rt`` at arc lengths ``sigmas``
    (held at the end of the route past it) and its frames (:func:`planar_frames`)."""
    fr = planar_frames(model, th, rt, np.minimum(sigmas, rt.sigma[-1]))
    names = list(fr["planar_points"])
    R = model.rover
    return {"pos": fr["planar_pos"], "links": _links(R, names), "radius": float(fr["radius"]),
            "wheels": [names.index(w.centre) for w in R.wheels], "color": color,
            "springs": _springs(R, names), "label": label}, fr


def _route(model: RoverModel, th: np.ndarray) -> Any:
    """The route an animation draws (5 mm steps: finer than a frame's travel)."""
    return build_route(model, th, step=5e-3)


def animate_planar(model: RoverModel, out: str | Path, theta: np.ndarray | None = None,
                   fps: float = 12.0, speed: float | None = None) -> int:
    """GIF of the planar model crossing its route at ``speed`` (default: the drive speed).

    Parameters
    ----------
    model : RoverModel
        The rover on the terrain to cross.
    out : str or Path
        The GIF (written atomically).
    theta : ndarray, optional
        Parameter values (default: the description's).
    fps : float
        Frames per second of the crossing's time (at most MAX_FRAMES frames).
    speed : float, optional
        Speed of the reference wheel, m/s (default: the description's drive speed).

    Returns
    -------
    int
        Frames written.
    """
    th = model.theta0 if theta is None else theta
    u = model.rover.drive.speed if speed is None else speed
    rt = _route(model, th)
    T = float(rt.sigma[-1]) / u
    n = int(min(MAX_FRAMES, max(2, T * fps)))
    times = np.linspace(0, T, n)
    layer, fr = _planar_layer(model, th, rt, times * u, "C0", "planar model")
    R = model.rover
    return _draw_frames(Path(out), (fr["ground_x"], fr["ground_y"]), [("", [layer])],
                        times, f"{R.name} on {model.terrain.name} at {u:g} m/s",
                        fps=n / T if T > 0 else fps)


def animate_study(initial: RoverModel, optimized: RoverModel, out: str | Path,
                  theta0: np.ndarray | None = None, theta1: np.ndarray | None = None,
                  fps: float = 12.0, title: str = "") -> int:
    """GIF of a study's two designs crossing the same terrain at the same speed (the
    optimized design's drive speed): the initial above, the optimized below, at the same
    instant; each held at the end of its route once there.

    Parameters
    ----------
    initial, optimized : RoverModel
        The two designs on the same terrain.
    out : str or Path
        The GIF (written atomically).
    theta0, theta1 : ndarray, optional
        Their parameter values (default: their descriptions').
    fps : float
        Frames per second of the crossing's time (at most MAX_FRAMES frames).

    Returns
    -------
    int
        Frames written.
    """
    th0 = initial.theta0 if theta0 is None else theta0
    th1 = optimized.theta0 if theta1 is None else theta1
    u = optimized.rover.drive.speed
    rt0, rt1 = _route(initial, th0), _route(optimized, th1)
    T = max(float(rt0.sigma[-1]), float(rt1.sigma[-1])) / u
    n = int(min(MAX_FRAMES, max(2, T * fps)))
    times = np.linspace(0, T, n)
    l0, fr = _planar_layer(initial, th0, rt0, times * u, "0.45", "initial design")
    l1, _ = _planar_layer(optimized, th1, rt1, times * u, "C0", "optimized design")
    name = title or optimized.rover.name
    return _draw_frames(Path(out), (fr["ground_x"], fr["ground_y"]),
                        [("initial", [l0]), ("optimized", [l1])], times,
                        f"{name} on {optimized.terrain.name} at {u:g} m/s",
                        fps=n / T if T > 0 else fps)


def _summary(folder: Path) -> dict:
    """The rover, terrain and speed a validate-mujoco run's summary.json names."""
    src = folder / "summary.json"
    try:
        s = json.loads(src.read_text())
        return {"rover": str(s["rover"]), "terrain": str(s["terrain"]),
                "speed_m_s": float(s["speed_m_s"])}
    except FileNotFoundError:
        raise ConfigError(str(src), "<file>", "missing: not a validate-mujoco run") from None
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(str(src), "<file>", f"not the run's summary ({type(e).__name__})"
                          ) from None


def animate_mujoco_run(folder: str | Path, out: str | Path, fps: float = MUJOCO_FPS) -> int:
    """GIF of a ``validate-mujoco`` run: MuJoCo's poses (left side and middle links) over the
    planar poses at the same arc length.

    Parameters
    ----------
    folder : str or Path
        The run folder (frames.npz, rover.yaml, summary.json).
    out : str or Path
        The GIF (written atomically).
    fps : float
        Frames per second of the run's time (its recorded poses thinned to it).

    Returns
    -------
    int
        Frames written.

    Raises
    ------
    ConfigError
        A run file that is missing, unreadable, or not of the run's rover.
    """
    folder = Path(folder)
    fr = load_frames(folder)
    rover = load_rover(folder / "rover.yaml")
    summary = _summary(folder)
    sites = list(fr["site_names"])
    names = list(fr["planar_points"])
    for w in rover.wheels:
        if w.centre not in names:
            raise ConfigError(str(folder / "frames.npz"), "planar_points", f"has no {w.centre}: "
                              "the frames are not of the run's rover.yaml")
    # The MuJoCo layer: each point's site on the left side (or in the middle).
    col = []
    for n in names:
        for cand in (n, f"{n}_left"):
            if cand in sites:
                col.append(sites.index(cand))
                break
        else:
            col.append(-1)
    wc = []
    for w in rover.wheels:
        cands = (f"centre_{w.name}", f"centre_{w.name}_left", w.centre, f"{w.centre}_left")
        found = [sites.index(c) for c in cands if c in sites]
        if not found:
            raise ConfigError(str(folder / "frames.npz"), "site_names", f"has no site of "
                              f"wheel {w.name}: the frames are not of the run's rover.yaml")
        wc.append(found[0])
    mpos = fr["sites"][:, [c if c >= 0 else 0 for c in col], :]
    mpos = np.concatenate([mpos, fr["sites"][:, wc, :]], axis=1)
    mnames = names + [f"__wheel_{w.name}" for w in rover.wheels]
    keep = _thin(fr["t"], fps)
    times, mpos, ppos = fr["t"][keep], mpos[keep], fr["planar_pos"][keep]
    r = float(fr["radius"])
    layers = [
        {"pos": ppos, "links": _links(rover, names), "radius": r, "lw": 4,
         "wheels": [names.index(w.centre) for w in rover.wheels], "color": "0.6",
         "springs": _springs(rover, names), "label": "planar model"},
        {"pos": mpos, "links": _links(rover, [n if c >= 0 else "" for n, c in zip(
            names, col, strict=True)]), "radius": r,
         "wheels": list(range(len(names), len(mnames))), "color": "C3", "label": "MuJoCo"},
    ]
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 0.1
    return _draw_frames(Path(out), (fr["ground_x"], fr["ground_y"]), [("", layers)], times,
                        f"{summary['rover']} on {summary['terrain']} at "
                        f"{summary['speed_m_s']} m/s: MuJoCo over the planar model",
                        fps=1 / dt)


def render_mujoco_run(folder: str | Path, out: str | Path, width: int = 640,
                      height: int = 320, fps: float = MUJOCO_FPS) -> int:
    """GIF of a ``validate-mujoco`` run rendered by MuJoCo off-screen (side view following
    the rover). Needs headless OpenGL (``MUJOCO_GL=egl``).

    Parameters
    ----------
    folder : str or Path
        The run folder (frames.npz, model.xml).
    out : str or Path
        The GIF (written atomically).
    width, height : int
        Image size, pixels.
    fps : float
        Frames per second of the run's time (its recorded poses thinned to it).

    Returns
    -------
    int
        Frames written.

    Raises
    ------
    ConfigError
        A run file that is missing, unreadable or does not match the model.
    UsageError
        MuJoCo is not installed, or cannot render here (no OpenGL context).
    """
    # Before MuJoCo is first imported: it picks its OpenGL backend then.
    os.environ.setdefault("MUJOCO_GL", "egl")
    mujoco = import_mujoco()
    folder = Path(folder)
    fr = load_frames(folder)
    try:
        m = mujoco.MjModel.from_xml_path(str(folder / "model.xml"))
    except ValueError as e:  # missing or broken: MuJoCo's parser says which
        raise ConfigError(str(folder / "model.xml"), "<file>", "cannot be loaded by MuJoCo ("
                          f"{str(e).splitlines()[0][:120]})") from None
    if fr["qpos"].shape[1] != m.nq:
        raise ConfigError(str(folder / "frames.npz"), "qpos", f"{fr['qpos'].shape[1]} "
                          f"coordinates per frame; model.xml has {m.nq}")
    d = mujoco.MjData(m)
    try:
        renderer = mujoco.Renderer(m, height, width)
    except Exception as e:  # no OpenGL context: a clear line instead of a GL traceback
        raise UsageError(f"MuJoCo cannot render here ({type(e).__name__}: "
                         f"{str(e).splitlines()[0][:120]}); headless rendering needs EGL "
                         "(MUJOCO_GL=egl) or OSMesa") from None
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 2.2, 90.0, -8.0
    times = fr["t"]
    keep = _thin(times, fps)
    images = []
    for k in keep:
        d.qpos[:] = fr["qpos"][k]
        mujoco.mj_forward(m, d)
        cam.lookat[:] = [d.qpos[0] + m.body_pos[1][0] + 0.3, 0.0, 0.15]
        renderer.update_scene(d, cam)
        images.append(Image.fromarray(renderer.render()).quantize(
            colors=GIF_COLOURS * 2, method=Image.Quantize.MEDIANCUT))
    renderer.close()
    dt = float(np.median(np.diff(times[keep]))) if len(keep) > 1 else 0.1
    _save_gif(images, Path(out), dt)
    return len(images)




def animate_source(source: str | Path, out: str | Path, terrain: str | Path | None = None,
                   render: bool = False, fps: float = 12.0) -> int:
    """A GIF of whatever ``source`` is: a validate-mujoco run folder (frames.npz; MuJoCo over
    the planar model, or MuJoCo's own rendering with ``render``), a study run folder
    (design.yaml: its design crossing the study's terrain, or ``terrain``) or a rover file
    (crossing ``terrain``, default the reference bump).

    Parameters
    ----------
    source : str or Path
        The run folder or rover file.
    out : str or Path
        The GIF.
    terrain : str or Path, optional
        The ground to cross (not for a validate-mujoco run, which has its own).
    render : bool
        MuJoCo's rendering of a validate-mujoco run instead of the drawn frames.
    fps : float
        Frames per second of the crossing's time.

    Returns
    -------
    int
        The frames written.

    Raises
    ------
    ArgumentError
        Naming ``source``, ``terrain`` or ``render`` when they do not fit the source.
    """
    src = Path(source)
    if not src.is_dir():
        if render:
            raise ArgumentError("render", "only a validate-mujoco run can be rendered")
        return animate_planar(RoverModel.from_files(src, terrain), out, fps=fps)
    if (src / "frames.npz").is_file():
        if terrain:
            raise ArgumentError("terrain", "a validate-mujoco run has its own terrain")
        return (render_mujoco_run(src, out, fps=fps) if render
                else animate_mujoco_run(src, out, fps=fps))
    if not (src / "design.yaml").is_file():
        raise ArgumentError("source", f"{src} is neither a validate-mujoco run (frames.npz) "
                            "nor a study run (design.yaml)")
    if render:
        raise ArgumentError("render", "only a validate-mujoco run can be rendered")
    st_file = src / "study.yaml"
    if not st_file.is_file():
        raise ConfigError(str(st_file), "<file>", "missing: a study run folder has the study it "
                          "ran (study.yaml)")
    st = read_yaml(st_file)
    if not isinstance(st, dict) or not isinstance(st.get("rover"), str):
        raise ConfigError(str(st_file), "<top>", "not the study a run wrote (a mapping naming "
                          "its rover)")
    if terrain is None:
        terrain = st.get("terrain")
        if "ground_class" in st:
            raise ArgumentError("terrain", f"{src} is a study over seeded profiles of a class "
                                "of ground, which are not files; give the terrain to cross")
        if not isinstance(terrain, str):
            raise ArgumentError("terrain", f"{src} is a study over several terrains (or names "
                                "none); give the one to cross")
        terrain = str(src / terrain)  # as a study's paths: relative to its file
    optimized = RoverModel.from_files(src / "design.yaml", terrain)
    initial = _initial_design(src, st, terrain)
    if initial is None:  # the study's rover file is gone: the design alone
        return animate_planar(optimized, out, fps=fps)
    return animate_study(initial[0], optimized, out, initial[1], fps=fps,
                         title=str(st.get("name", optimized.rover.name)))


def _initial_design(src: Path, st: dict, terrain: str | Path
                    ) -> tuple[RoverModel, np.ndarray] | None:
    """A study run's initial design: the study's rover with the design's initial values
    (None where the study names no rover file that is still there)."""
    rover = st.get("rover")
    if not isinstance(rover, str) or not (src / rover).is_file():
        return None
    model = RoverModel.from_files(src / rover, terrain)
    th = np.array(model.theta0, dtype=float)
    names = list(model.rover.parameter_names)
    design = st.get("design") if isinstance(st.get("design"), dict) else {}
    for name, spec in design.items():
        if name in names and isinstance(spec, dict) and "initial" in spec:
            try:
                th[names.index(name)] = float(spec["initial"])
            except (TypeError, ValueError):
                raise ConfigError(str(src / "study.yaml"), f"design.{name}.initial",
                                  f"must be a number, got {spec['initial']!r}") from None
    return model, th


__all__ = ["animate_mujoco_run", "animate_planar", "animate_source", "animate_study",
           "render_mujoco_run"]
