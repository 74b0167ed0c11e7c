"""Rover descriptions: bodies, joints, wheels, loops, springs and motors as data.

A rover is a description, not code. Points are written in the frame of the body that
carries them, ``[base, angle, [dx, dy]]`` meaning ``base + Λ(angle)·[dx, dy]``, with
offsets given as expressions of named parameters. The root wheel's centre lies on its
offset path; every other wheel centre and every ``loops`` entry is a closure equation.
The machinery in :mod:`rover_opt.rover.kinematics` and :mod:`rover_opt.rover.dynamics` reads
only this. This module holds the description's dataclasses and its limits; the check of
parameter values is :mod:`rover_opt.rover.parameter_values`, reading a rover file into a
description :mod:`rover_opt.rover.rover_file`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace

from rover_opt.core.errors import ConfigError

# Limits of a description: generous, but beyond them a value was mistyped (and would make the
# route, and every scan along it, absurdly long).
MIN_WHEEL_RADIUS = 1e-3   # m (a smaller one overflows the wheel rates E ~ 1/r)
MAX_WHEEL_RADIUS = 10.0   # m
MAX_X_GUESS = 20.0        # m, |x_guess| of any wheel
MAX_TRACK = 20.0          # m, three_d.track
MAX_SPEED = 100.0         # m/s: drive speed and top speed (and a study's speed)
MIN_SPEED = 1e-3          # m/s: slower, times (∝ 1/u) and energies explode
MAX_WHEELS = 20           # planar wheels
MAX_WHEEL_COUNT = 10      # physical wheels a planar wheel stands for
MIN_TYRE_STIFFNESS = 1e3  # N/m: softer sinks by more than a few cm under a wheel's load
MAX_TYRE_STIFFNESS = 1e8  # N/m: stiffer is a rigid wheel MuJoCo's time step cannot resolve
MAX_TYRE_DAMPING = 1e6    # N·s/m
MAX_ENTRIES = 200         # entries of parameters, angles, points, loops, bodies, springs, links
# No parameter, offset, mass, stiffness, motor, ground or controller constant of a rover is
# larger in SI units; larger ones (1e300) overflow to NaN in the dynamics instead of failing.
MAX_MAGNITUDE = 1e6


@dataclass(frozen=True)
class PointDef:
    """``base + Λ(angle)·offset`` (angle None: a fixed world offset), or the midpoint of two."""

    base: str | None = None
    angle: str | None = None
    offset: tuple[str | float, str | float] = (0.0, 0.0)
    mid: tuple[str, str] | None = None


@dataclass(frozen=True)
class Wheel:
    """A planar wheel: centre point, carrier angle, physical wheels it stands for."""

    name: str
    centre: str
    carrier: str
    count: int = 1
    x_guess: float = 0.0


@dataclass(frozen=True)
class Tyre:
    """A tyre's radial stiffness (N/m) and damping (N·s/m), per physical wheel: the contact
    softness of the MuJoCo export (docs/model.md §13.1; the planar model's wheel is rigid)."""

    stiffness: float
    damping: float


@dataclass(frozen=True)
class Body:
    """A massive rigid body (wheels are added separately)."""

    name: str
    angle: str
    mass: str | float
    inertia: str | float
    com: str


@dataclass(frozen=True)
class SpringPart:
    """What a real coil spring allows (docs/model.md §17.2): None leaves a limit open.

    Attributes
    ----------
    max_extension, max_compression : expression or None
        Largest stretch |R| − l0 and squeeze l0 − |R| from the free length, m (≥ 0; 0: that
        way is not allowed, e.g. a compression spring lifting off its seat).
    max_force : expression or None
        Largest |tension|, N.
    """

    max_extension: str | float | None = None
    max_compression: str | float | None = None
    max_force: str | float | None = None

    @property
    def any(self) -> bool:
        return any(v is not None for v in (self.max_extension, self.max_compression,
                                            self.max_force))


@dataclass(frozen=True)
class Spring:
    """A linear spring between two points: tension F_i + k·(|R| − l0) along R = b − a.

    ``initial_tension`` F_i (N) is an extension spring's wound-in preload (0: a plain linear
    spring, the paper's); ``part`` holds the limits of the real part.
    """

    name: str
    a: str
    b: str
    stiffness: str | float
    free_length: str | float
    initial_tension: str | float = 0.0
    part: SpringPart = SpringPart()


@dataclass(frozen=True)
class Motors:
    """Per physical wheel: stall torque (N·m), no-load speed (rad/s), copper-loss coefficient c
    (W/(N·m)²), and the gearbox's friction at the wheel: a Coulomb torque (N·m) and a viscous
    coefficient (N·m·s/rad), both 0 by default (the paper's lossless gearbox)."""

    stall_torque: float
    no_load_speed: float
    loss_coefficient: float
    friction_torque: float = 0.0
    viscous_friction: float = 0.0


@dataclass(frozen=True)
class Battery:
    """What the battery sees beyond the motors' own power (docs/model.md §17.5).

    Attributes
    ----------
    regen_efficiency : float
        η in [0, 1]: the share of a braking motor's power (P < 0) that returns to the battery
        (1: all of it, the default; 0: none).
    housekeeping_power : float
        P0, W: electronics, computers and heaters, drawn all the time (default 0).
    """

    regen_efficiency: float = 1.0
    housekeeping_power: float = 0.0


#: Largest |slip| at which a wheel in soft soil must develop its pull (``ground.max_slip``):
#: about where the drawbar pull of sands stops growing, and where rover controllers cap it.
DEFAULT_MAX_SLIP = 0.3


@dataclass(frozen=True)
class Ground:
    """Friction coefficient μ, the least normal force N_min (N), and on soft soil the largest
    slip a wheel may run at (docs/model.md §18.2)."""

    mu: float
    N_min: float = 0.0
    max_slip: float = DEFAULT_MAX_SLIP


@dataclass(frozen=True)
class Drive:
    """Drive speed u (m/s) of the reference wheel, top speed, and PI speed-controller gains."""

    speed: float
    top_speed: float
    kp: float = 3.0
    ki: float = 6.0


@dataclass(frozen=True)
class Checks:
    """Geometric features the design study constrains (docs/model.md §8.3).

    Attributes
    ----------
    same_track : pairs of wheel names that can collide (they share a track)
    clearance_points : body points that must stay above the ground
    transmission : (a, joint, b) triples: the angle at ``joint`` between the links to ``a``
        and ``b`` (a four-bar's transmission angle) must stay away from 0 and π
    """

    same_track: tuple[tuple[str, str], ...] = ()
    clearance_points: tuple[str, ...] = ()
    transmission: tuple[tuple[str, str, str], ...] = ()


@dataclass(frozen=True)
class ThreeD:
    """What the planar model leaves out and a 3D export needs (docs/model.md §13).

    Attributes
    ----------
    track : float or None
        Lateral distance between the left and right wheel of a pair, m (None: 0.8 × the
        larger of the ``x_guess`` spread and four wheel radii).
    differential : str or None
        A point of the root body: the root body is then one rocker per side pivoting there,
        and the body between them pitches at the mean of the two (the rocker-bogie's
        differential). None: the root body is one rigid body.
    """

    track: float | None = None
    differential: str | None = None


@dataclass(frozen=True)
class Material:
    """A structural material: density (kg/m³), yield strength (Pa), Young's modulus (Pa)."""

    density: float
    yield_strength: float
    youngs_modulus: float | None = None


@dataclass(frozen=True)
class Section:
    """A member's cross-section: a ``round_tube`` (outer diameter D) or ``square_tube`` (outer
    side a) of wall t, m, as expressions of parameters; or, with ``shape`` None, only a
    ``mass_per_length`` (kg/m), which has no stress check."""

    shape: str | None = None
    outer: str | float | None = None
    wall: str | float | None = None
    mass_per_length: str | float | None = None


@dataclass(frozen=True)
class Member:
    """A straight member from point ``a`` to ``b``; ``(dx, dy)`` is b − a in its frame, m."""

    a: str
    b: str
    dx: str | float
    dy: str | float


@dataclass(frozen=True)
class StructureLink:
    """A link built of members of one section and material, on one rigid frame (an angle);
    ``count`` physical links side by side (like a wheel's count) share its loads."""

    name: str
    frame: str
    section: str
    material: str | None
    members: tuple[Member, ...]
    count: int = 1


@dataclass(frozen=True)
class Structure:
    """Links as real members, with masses from their lengths: read by
    :mod:`rover_opt.rover.structure`, which adds a body per member to the description.

    Attributes
    ----------
    materials, sections : dict
        By name.
    links : tuple of StructureLink
    joints : dict of str to float
        Point masses of pins and bearings at link vertices, kg.
    joint_link : dict of str to str
        The link whose frame carries each joint mass (the first link with that vertex).
    bodies, points : tuple of str
        Names of the generated bodies and of their centre-of-mass points.
    """

    materials: dict[str, Material]
    sections: dict[str, Section]
    links: tuple[StructureLink, ...]
    joints: dict[str, float]
    joint_link: dict[str, str]
    bodies: tuple[str, ...] = ()
    points: tuple[str, ...] = ()


@dataclass(frozen=True)
class RoverDescription:
    """A planar rover. Build with :func:`~rover_opt.rover.rover_file.load_rover` or
    :func:`~rover_opt.rover.rover_file.rover_from_dict`.

    The coordinate vector used throughout is ``c = [x_1 … x_nw, angle_1 … angle_na]``:
    contact abscissas of the wheels in the order of ``wheels`` (m), then the body angles
    in the order of ``angles`` (rad). Wheel angles φ_j are eliminated by rolling.
    """

    name: str
    parameters: dict[str, float]
    positive: tuple[str, ...]
    angles: dict[str, float]
    root: str
    reference_wheel: str
    wheel_radius: str
    wheel_mass: str | float
    wheel_inertia: str | float
    wheels: tuple[Wheel, ...]
    points: dict[str, PointDef]
    loops: dict[str, tuple[str, str]]
    bodies: tuple[Body, ...]
    springs: tuple[Spring, ...]
    motors: Motors
    ground: Ground
    drive: Drive
    links: tuple[tuple[str, ...], ...] = ()
    checks: Checks = Checks()
    three_d: ThreeD = ThreeD()
    battery: Battery = Battery()
    structure: Structure | None = None
    #: The rim's width (m) and grousers (count, height in m): for soft soil only.
    wheel_width: str | float | None = None
    grousers: tuple[int, str | float] = (0, 0.0)
    #: The tyre's stiffness and damping (the MuJoCo export's contact; None: MuJoCo's default).
    tyre: Tyre | None = None
    source: str = "<dict>"
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_wheels(self) -> int:
        return len(self.wheels)

    @property
    def wheel_names(self) -> list[str]:
        return [w.name for w in self.wheels]

    @property
    def coordinate_names(self) -> list[str]:
        return [f"x_{w.name}" for w in self.wheels] + list(self.angles)

    @property
    def ref_index(self) -> int:
        return self.wheel_names.index(self.reference_wheel)

    @property
    def root_index(self) -> int:
        return self.wheel_names.index(self.root)

    @property
    def counts(self) -> list[int]:
        return [w.count for w in self.wheels]

    @property
    def parameter_names(self) -> list[str]:
        return list(self.parameters)

    def with_parameters(self, **values: float) -> RoverDescription:
        """A copy with some parameter values changed (names must exist)."""
        for k in values:
            if k not in self.parameters:
                raise ConfigError(self.source, f"parameters.{k}", "not a parameter of this rover")
        params = dict(self.parameters)
        params.update({k: float(v) for k, v in values.items()})
        raw = copy.deepcopy(self.raw)
        if raw:
            raw["parameters"] = params
        return replace(self, parameters=params, raw=raw)

    def to_dict(self) -> dict:
        """The description as a YAML-ready mapping that
        :func:`~rover_opt.rover.rover_file.rover_from_dict` loads back."""
        out = copy.deepcopy(self.raw)
        out["parameters"] = {k: float(v) for k, v in self.parameters.items()}
        return out

    @property
    def physical_parameters(self) -> dict[str, str]:
        """Parameters that a mass, inertia, spring stiffness or free length, or the wheel radius
        is written with directly (they must stay > 0): name → the first key using it."""
        out: dict[str, str] = {}
        for key, e, _ in physical_quantities(self):
            if isinstance(e, str) and e.strip() in self.parameters:
                out.setdefault(e.strip(), key)
        return out


def physical_quantities(rover: RoverDescription) -> list[tuple[str, str | float, str]]:
    """Every quantity of a description that must be > 0, as ``(key, expression, what)``.

    ``what`` names the quantity with its unit, e.g. ``"a mass, kg"``: the wheel radius (m),
    wheel and body masses (kg) and inertias (kg·m²), spring stiffness (N/m) and free length (m);
    with a structure, its sections' walls and masses per length, half the outer size less the
    wall, and its members' squared lengths.
    """
    out: list[tuple[str, str | float, str]] = [
        ("wheel.radius", rover.wheel_radius, "the wheel radius, m"),
        ("wheel.mass", rover.wheel_mass, "a mass, kg"),
        ("wheel.inertia", rover.wheel_inertia, "an inertia, kg·m²")]
    if rover.wheel_width is not None:
        out.append(("wheel.width", rover.wheel_width, "the wheel width, m"))
    st = rover.structure
    for name, s in (st.sections.items() if st is not None else ()):
        key = f"structure.sections.{name}"
        if s.shape is None:
            out.append((f"{key}.mass_per_length", s.mass_per_length, "a mass per length, kg/m"))
        else:
            out += [(f"{key}.wall", s.wall, "a wall thickness, m"),
                    (f"{key}.wall", f"({s.outer})/2-({s.wall})", "half the outer size less the "
                     "wall, m: the wall must be thinner than half the section")]
    for ln in (st.links if st is not None else ()):
        out += [(f"structure.links.{ln.name}.members[{i}]", f"({m.dx})**2+({m.dy})**2",
                 "a member's squared length, m²") for i, m in enumerate(ln.members)]
    for b in rover.bodies:
        out += [(f"bodies.{b.name}.mass", b.mass, "a mass, kg"),
                (f"bodies.{b.name}.inertia", b.inertia, "an inertia, kg·m²")]
    for i, sp in enumerate(rover.springs):
        out += [(f"springs[{i}].stiffness", sp.stiffness, "a spring stiffness, N/m"),
                (f"springs[{i}].free_length", sp.free_length, "a spring free length, m")]
        if sp.part.max_force is not None:
            out.append((f"springs[{i}].part.max_force", sp.part.max_force,
                        "a spring's largest force, N"))
    return out
