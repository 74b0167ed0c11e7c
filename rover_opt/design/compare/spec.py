"""A comparison's specification (:func:`load_compare`). Compare designs on every metric: designs
optimized for different objectives (how good is a straight-CG design, the authors' earlier
kinematic criterion, when judged dynamically?), and rovers of different topologies, each at its
own optimum for the same course (which topology should be built for it?).

A compare file lists studies. Without ``objectives`` each study runs as written. With
``objectives`` each study (one per rover) runs once per objective, every run with the keys of
``common`` (e.g. the same course) and the objective's own keys set. ``normalize`` gives every
rover the same total mass and wheel radius first (one parameter, the body mass by default,
makes up the difference), and the same motors or motors of the same strength per weight
(:mod:`.normalize`). Every design, the initial ones included, is then scored on every
metric: the studies' re-run metrics and the highest step each climbs with optimal and with
equal torques (:func:`~rover_opt.analysis.climb.climb_height`, on the design file it wrote).
"""

from __future__ import annotations

import copy
import json
import logging
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rover_opt.core.config import (
    brief,
    expect_kind,
    keys,
    label,
    mapping,
    number,
    read_yaml,
    sequence,
)
from rover_opt.core.errors import ConfigError
from rover_opt.core.runs import atomic_write
from rover_opt.design.compare.normalize import (
    keep_normalized,
    no_load_ground_speed,
    normalize_motors,
    normalize_rover,
    parse_normalization,
    stall_pull_per_weight,
    total_mass,
)
from rover_opt.design.nlp.problem import OBJECTIVES as RIGID_OBJECTIVES
from rover_opt.design.nlp.soil_rows import SOIL_OBJECTIVES
from rover_opt.design.study import load_study
from rover_opt.ground.terrain_file import load_terrain
from rover_opt.rover.rover_file import load_rover, rover_from_dict

log = logging.getLogger("rover_opt")

COMPARE_KEYS = {"name", "description", "studies", "objectives", "common", "normalize", "climb",
                "draw_on", "soil"}
# Study keys a compare may set for every study (``common``) or per objective. Rover, design
# and name stay each study's own. Per objective only keys that leave the initial design's
# re-run as it is (a rover's initial row is scored once).
#: A derived study may optimize any objective a study may: on soil also the soil's.
OBJECTIVES = RIGID_OBJECTIVES + SOIL_OBJECTIVES
SETTABLE_KEYS = {"terrain", "terrains", "aggregate", "speed", "nodes", "verify_factor",
                 "route_margin", "torques", "constraints", "solver", "quick"}
OBJECTIVE_KEYS = {"aggregate", "solver", "quick"}
# The initial rows' label; the compare folder's own files (a study's folder takes its name).
RESERVED_DESIGNS = {"initial"}
RESERVED_FOLDERS = {"inputs", "compare.csv", "compare.png", "summary.json",
                    "worst_states.png", ".rover-opt-run.json"}
MERGED_KEYS = {"constraints", "solver", "quick"}  # merged one level deep, the rest replaced
CLIMB_COLUMNS = ("climb_height_over_r_optimal", "climb_height_over_r_equal")
#: Columns of the crossing of a soft-soil terrain (``soil:``; docs/model.md §18.2): whether each
#: controller crosses, the drive's energy with the soil's losses (inf: stuck) and per metre
#: (each design crosses its own route: a longer rover a longer one), the deepest rut and the
#: largest slip (with the optimal controller).
SOIL_COLUMNS = ("soil_crosses_optimal", "soil_crosses_equal", "soil_energy_J",
                "soil_energy_J_per_m", "soil_max_sinkage_mm", "soil_max_slip")
SOIL_STEP = 0.02         # m, spacing of the states of the soil crossing
COURSE_COLUMNS = ("course_energy_J", "course_energy_J_per_m")
#: Which way each column of the table is better (compare.png says so on every panel): the
#: margins, clearances, tip-over angles, climb heights and soil crossings are better higher;
#: everything a design costs or needs (energy, torque, friction, time, mass, sinkage) lower.
HIGHER_IS_BETTER = ("min_normal_margin_N", "min_clearance_m", "structural_margin",
                    "tipover_side_slope_deg", "tipover_side_slope_locked_deg",
                    "tipover_uphill_deg", "tipover_downhill_deg", *CLIMB_COLUMNS,
                    "soil_crosses_optimal", "soil_crosses_equal")
LOWER_IS_BETTER = ("energy_J", "energy_J_per_m", "peak_torque_Nm", "cg_straightness_m",
                   "max_friction_use", "mu_required_optimal", "mu_required_equal",
                   "traversal_time_s", "battery_energy_J", "battery_energy_J_per_m", "mass_kg",
                   *COURSE_COLUMNS, "soil_energy_J", "soil_energy_J_per_m",
                   "soil_max_sinkage_mm", "soil_max_slip")
BETTER = {**dict.fromkeys(HIGHER_IS_BETTER, "higher"), **dict.fromkeys(LOWER_IS_BETTER, "lower")}
MAX_STUDIES = 20
CLIMB_TOL = 1e-3         # m, the bisection tolerance of the climb heights
CLIMB_TOL_QUICK = 5e-3
CLIMB_STEP = 2e-3        # m, spacing of the states on each step tried (as `rover-opt climb`)
DRAW_STEP = 2e-3         # m, spacing of the states searched for the worst one


@dataclass(frozen=True)
class ClimbSettings:
    """The climb-height columns: friction coefficient (None: each rover's own), speed (m/s),
    bisection tolerance (m)."""

    mu: float | None
    speed: float
    tol: float


@dataclass(frozen=True)
class SoilScore:
    """The soil columns' settings: a terrain with soil (its path), the speed (m/s; None: each
    rover's drive speed) and the spacing of the states (m)."""

    terrain: str
    speed: float | None
    step: float


@dataclass(frozen=True)
class Run:
    """One study of a comparison: the rover (label) and design (label) of its optimized row,
    the study file it came from, and the derived study file it runs (in ``inputs/``)."""

    rover: str
    design: str
    base: Path
    file: str       # name of the derived study in inputs/
    folder: str     # its run folder inside the compare folder
    rover_file: str  # name of the (normalized) rover in inputs/


@dataclass(frozen=True)
class CompareSpec:
    """A parsed compare file; ``files`` maps names in ``inputs/`` to their YAML text."""

    name: str
    source: str
    runs: tuple[Run, ...]
    files: dict[str, str]
    rovers: dict[str, dict[str, Any]]  # rover label -> total mass, physical wheels, motors
    climb: ClimbSettings | None
    draw_on: str | None
    topologies: bool  # objectives given: rows labelled by rover and objective
    soil: SoilScore | None = None


# ---- parsing --------------------------------------------------------------------------------

def _absolute(study: dict, base: Path) -> dict:
    """``study`` with its rover and terrain paths absolute (they were relative to ``base``)."""
    out = copy.deepcopy(study)
    for k in ("rover", "terrain"):
        if isinstance(out.get(k), str):
            out[k] = str((base / out[k]).resolve())
    if isinstance(out.get("terrains"), list):
        for t in out["terrains"]:
            if isinstance(t, dict) and isinstance(t.get("file"), str):
                t["file"] = str((base / t["file"]).resolve())
            # a bare string entry is left for the study's own message
    return out


def _set(study: dict, settings: dict) -> dict:
    """Apply compare settings: mappings in MERGED_KEYS merged one level, others replaced; a
    terrain replaces terrains (and aggregate) and the other way round."""
    out = copy.deepcopy(study)
    if "terrains" in settings:
        out.pop("terrain", None)
    if "terrain" in settings:
        out.pop("terrains", None)
        out.pop("aggregate", None)
    for k, v in settings.items():
        if k in MERGED_KEYS and isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **copy.deepcopy(v)}
        else:
            out[k] = copy.deepcopy(v)
    return out


def _settings(src: str, key: str, raw: Any, base: Path, allowed: set[str] = SETTABLE_KEYS
              ) -> dict:
    """Study keys to set, their paths made absolute (relative to the compare file)."""
    d = mapping(src, key, raw if raw is not None else {})
    keys(src, key, d, allowed)
    if "terrain" in d and "terrains" in d:
        raise ConfigError(src, f"{key}.terrains", "give terrain (one) or terrains (a course), "
                          "not both")
    return _absolute(d, base)


def _objectives(src: str, raw: Any, base: Path) -> dict[str, dict] | None:
    if raw is None:
        return None
    if isinstance(raw, list):
        for i, o in enumerate(sequence(src, "objectives", raw, len(OBJECTIVES))):
            if not isinstance(o, str):
                raise ConfigError(src, f"objectives[{i}]", f"must be an objective name, got "
                                  f"{brief(o)}; give settings as a mapping "
                                  "{energy: {aggregate: sum}}")
            if raw.index(o) != i:
                raise ConfigError(src, f"objectives[{i}]", f"{o} is listed twice")
        raw = {o: {} for o in raw}
    d = mapping(src, "objectives", raw, len(OBJECTIVES))
    if not d:
        raise ConfigError(src, "objectives", "lists no objective")
    out = {}
    for o, spec in d.items():
        if o not in OBJECTIVES:
            raise ConfigError(src, f"objectives.{str(o)[:40]}", "unknown objective; allowed: "
                              + ", ".join(OBJECTIVES))
        out[o] = _settings(src, f"objectives.{o}", spec, base, OBJECTIVE_KEYS)
    return out


def load_compare(path: str | Path, quick: bool = False) -> CompareSpec:
    """Parse a compare file, derive (and normalize) every study it runs and check each one.

    Raises
    ------
    ConfigError
        Naming the compare file and its key; an error inside a derived study names the study
        it came from and the objective.
    """
    spec = Path(path)
    src = str(spec)
    d = mapping(src, "<top>", read_yaml(spec))
    expect_kind(src, d, "compare")
    keys(src, "", d, COMPARE_KEYS, ("studies",))
    if "description" in d and not isinstance(d["description"], str):
        raise ConfigError(src, "description", "must be a text")
    base = spec.resolve().parent
    studies = sequence(src, "studies", d["studies"], MAX_STUDIES)
    objectives = _objectives(src, d.get("objectives"), base)
    common = _settings(src, "common", d.get("common"), base)
    norm = parse_normalization(src, d.get("normalize"))
    if len(studies) < (1 if objectives else 2):
        raise ConfigError(src, "studies", "must list at least two study files" if not objectives
                          else "must list at least one study file")
    paths: list[Path] = []
    for i, p in enumerate(studies):
        if not isinstance(p, str) or not p.strip() or "\0" in p:
            raise ConfigError(src, f"studies[{i}]", f"must be the path of a study file, got "
                              f"{brief(p)}")
        try:
            sp = (base / p).resolve()
        except (OSError, RuntimeError) as e:  # RuntimeError: a symlink loop (Python < 3.13)
            raise ConfigError(src, f"studies[{i}]", f"cannot be resolved ({e})") from None
        if not sp.is_file():
            raise ConfigError(src, f"studies[{i}]", f"no such file: {sp}")
        if sp == spec.resolve():
            raise ConfigError(src, f"studies[{i}]", "is this compare file itself")
        paths.append(sp)
    stems = [p.stem for p in paths]
    if len(set(stems)) != len(stems):
        raise ConfigError(src, "studies", "two studies share a file name; their run folders "
                          "would collide")
    name = label(src, "name", d.get("name", spec.stem))  # it names the run folder

    files: dict[str, str] = {}
    runs: list[Run] = []
    rovers: dict[str, dict[str, Any]] = {}
    rover_files: dict[Path, tuple[str, str]] = {}  # rover file -> (label, name in inputs/)
    rover_names: dict[Path, Any] = {}               # rover file -> its description
    reference = None                                # normalize.motors: the first rover's
    for i, sp in enumerate(paths):
        head = read_yaml(sp)
        if isinstance(head, dict) and "objective" not in head and \
                ("studies" in head or "wheels" in head or "features" in head):
            kind = "compare" if "studies" in head else "rover" if "wheels" in head \
                else "terrain"
            raise ConfigError(src, f"studies[{i}]", f"{sp.name} is a {kind} file, not a study")
        load_study(sp, quick)  # valid as written, or its own message names it
        raw = mapping(str(sp), "<top>", read_yaml(sp))
        study = _absolute(raw, sp.parent)
        rpath = Path(study["rover"])
        if rpath in rover_files and objectives:
            raise ConfigError(src, f"studies[{i}]", f"a second study of rover "
                              f"'{rover_files[rpath][0]}'; a comparison with objectives takes "
                              "one study per rover")
        if rpath not in rover_files:
            rover = load_rover(rpath)
            rover_names[rpath] = rover
            if norm is not None:
                rover = normalize_rover(rover, norm, src)
                if norm.motors is not None:  # relative to the first rover, normalized
                    reference = reference or rover
                    rover = normalize_motors(rover, reference, norm.motors, src)
            rlabel = rover.name
            if objectives and rlabel in rovers:
                raise ConfigError(src, f"studies[{i}]", f"a second study of rover '{rlabel}'; a "
                                  "comparison with objectives takes one study per rover")
            k = 2
            while rlabel in rovers:  # two rover files of one name (studies as written)
                rlabel, k = f"{rover.name}_{k}", k + 1
            rfile = f"rover_{rlabel}.yaml"
            text = yaml.safe_dump(rover.to_dict(), sort_keys=False, allow_unicode=True)
            rover_from_dict(yaml.safe_load(text), rfile)  # the copy loads back as it is
            files[rfile] = _comment(f"{rover.name} from {rpath}" + (
                f", normalized by {src}" if norm is not None else "")) + text
            rover_files[rpath] = (rlabel, rfile)
            rovers[rlabel] = {"file": str(rpath), "total_mass_kg": total_mass(rover),
                              "wheel_radius_m": rover.parameters[rover.wheel_radius],
                              "physical_wheels": sum(rover.counts),
                              "motors": {"stall_torque": rover.motors.stall_torque,
                                         "no_load_speed": rover.motors.no_load_speed,
                                         "loss_coefficient": rover.motors.loss_coefficient},
                              "stall_pull_per_weight": stall_pull_per_weight(rover),
                              "no_load_ground_speed_m_s": no_load_ground_speed(rover)}
        rlabel, rfile = rover_files[rpath]
        if norm is not None:
            keep_normalized(src, i, study, norm, rover_names[rpath])
        study = _set(study, common)
        for obj, extra in (objectives or {None: {}}).items():
            st = _set(study, extra)
            st["rover"] = rfile
            if obj is not None:
                st["objective"] = obj
                st["name"] = f"{rlabel}_{obj}"
            folder = st["name"] if obj is not None else sp.stem
            design = obj if obj is not None else str(raw.get("name", sp.stem))
            if design in RESERVED_DESIGNS:
                raise ConfigError(src, f"studies[{i}]", f"a study name may not be {design!r} "
                                  "(the label of the initial designs' rows)")
            if folder in RESERVED_FOLDERS:
                raise ConfigError(src, f"studies[{i}]", f"a study's run folder may not be "
                                  f"{folder!r} (a file of the compare folder); rename it")
            fname = f"study_{folder}.yaml"
            files[fname] = _comment(f"{sp} as run by {src}") + yaml.safe_dump(
                st, sort_keys=False, allow_unicode=True)
            runs.append(Run(rlabel, design, sp, fname, folder, rfile))
    for what, vals in (("file name", [r.folder for r in runs]),
                       ("name", [(r.rover, r.design) for r in runs])):
        if len(set(vals)) != len(vals):
            raise ConfigError(src, "studies", f"two studies share a {what}; their rows or run "
                              "folders would collide")
    if norm is not None:
        unknown = set(norm.mass) - {"*"} - {r.rover for r in runs}
        if unknown:
            raise ConfigError(src, "normalize.mass", f"names no rover of the studies: "
                              f"{', '.join(sorted(unknown))}; rovers: "
                              + ", ".join(rovers))
    for k in ("physical_wheels", "motors"):
        if k == "motors" and norm is not None and norm.motors == "per_weight":
            continue  # they differ by design, for the same strength per weight
        if len({json.dumps(v[k]) for v in rovers.values()}) > 1:
            log.warning("[%s] the rovers differ in %s: %s", name, k.replace("_", " "),
                        "; ".join(f"{r}: {v[k]}" for r, v in rovers.items()))
    with tempfile.TemporaryDirectory() as tmp:  # every derived study checked before any solve
        write_inputs(Path(tmp), files)
        terrain_names = []
        for r in runs:
            try:
                st, _, terrain = load_study(Path(tmp) / r.file, quick)
            except ConfigError as e:
                if Path(e.source).parent != Path(tmp):
                    raise  # a rover or terrain file: its own message names it
                what = f"studies[{paths.index(r.base)}] ({r.base.name}" + (
                    f", objective {r.design})" if objectives else ")")
                raise ConfigError(src, what, f"{e.key}: {e.message}") from None
            terrain_names.append((r, [sc.name for sc in st.scenarios] or [terrain.name]))
    climb = _climb(src, d.get("climb", {}), quick)
    draw_on = d.get("draw_on")
    if draw_on is not None:
        if not isinstance(draw_on, str):
            raise ConfigError(src, "draw_on", f"must be the name of a terrain of the studies, "
                              f"got {brief(draw_on)}")
        for r, names in terrain_names:
            if draw_on not in names:
                raise ConfigError(src, "draw_on", f"{draw_on!r} is not a terrain of "
                                  f"{r.base.name} as run here; its terrains: {', '.join(names)}")
    return CompareSpec(name, src, tuple(runs), files, rovers, climb, draw_on, bool(objectives),
                       _soil(src, d.get("soil"), [v["wheel_radius_m"] for v in rovers.values()]))


def _soil(src: str, raw: Any, radii: list[float]) -> SoilScore | None:
    """The soil columns' settings: ``soil: {terrain, speed, step}`` (the terrain relative to
    the compare file, and with soil: or soil_patches:), or None."""
    if raw is None:
        return None
    d = mapping(src, "soil", raw)
    keys(src, "soil", d, {"terrain", "speed", "step"}, ("terrain",))
    t = d["terrain"]
    if not isinstance(t, str) or not t:
        raise ConfigError(src, "soil.terrain", f"must be a terrain file, got {brief(t)}")
    path = Path(t) if Path(t).is_absolute() else Path(src).parent / t
    # A soil terrain in wheel radii is checked at each rover's radius it will be scored with.
    terrain = [load_terrain(path, r) for r in sorted(set(radii)) or [None]][0]
    if not terrain.soft:
        raise ConfigError(src, "soil.terrain", f"{path.name} has no soil: give a terrain with "
                          "soil: or soil_patches: (e.g. configs/sand_bump.yaml)")
    speed = number(src, "soil.speed", d["speed"], positive=True, hi=10.0, unit="m/s") \
        if "speed" in d else None
    step = number(src, "soil.step", d.get("step", SOIL_STEP), lo=1e-3, hi=0.2, unit="m")
    return SoilScore(str(path.resolve()), speed, step)


def _climb(src: str, raw: Any, quick: bool) -> ClimbSettings | None:
    """The climb columns' settings (None: ``climb: false`` or ``{off: true}``)."""
    if raw is False:
        return None
    d = mapping(src, "climb", {} if raw is None or raw is True else raw)
    keys(src, "climb", d, {"mu", "speed", "tol", "off"})
    if "off" in d and not isinstance(d["off"], bool):
        raise ConfigError(src, "climb.off", "must be true or false")
    mu = number(src, "climb.mu", d["mu"], positive=True, hi=10.0) if "mu" in d else None
    speed = number(src, "climb.speed", d.get("speed", 0.0), nonneg=True, hi=10.0, unit="m/s")
    tol = number(src, "climb.tol", d.get("tol", CLIMB_TOL_QUICK if quick else CLIMB_TOL),
                 positive=True, lo=1e-5, hi=0.1, unit="m")
    return None if d.get("off") else ClimbSettings(mu, speed, tol)


def _comment(text: str) -> str:
    """A YAML comment line (a path may hold a line break)."""
    return "# " + " ".join(text.splitlines()) + "\n"


def write_inputs(folder: Path, files: dict[str, str]) -> None:
    """Write the derived studies and rovers (name → YAML text) into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for k, text in files.items():
        atomic_write(folder / k, text)
