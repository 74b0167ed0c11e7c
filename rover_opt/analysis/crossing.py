"""The states of a crossing: the samples of the route, the one-sided states at every kink of
the exact path, and the march through a dead point of the reference wheel (docs/model.md
§11.3, §11.4).

At a kink of the wheel-centre path the state of the linkage has two one-sided limits, one per
tangent: each is placed as its own state, :data:`KINK_EPS` from the kink along the crossing
wheel's path, so that a route maximum over the states is exact rather than sampled. Where the
reference wheel would have to stop or back up while the linkage moves on (a dead point), at
rest the crossing is marched on by another wheel's path position: the states (and μ_req) do
not depend on which wheel's position parameterizes them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from rover_opt.core.errors import AssemblyError
from rover_opt.core.util import raise_if_interrupted
from rover_opt.rover.dynamics import RoverModel

KINK_EPS = 1e-9      # m: a one-sided state sits this far from its kink along the wheel's path


@dataclasses.dataclass(frozen=True)
class SkippedKink:
    """A one-sided kink state that could not be placed: its label ('w3 after kink 1') and
    the coordinates of the nearest route sample on its side and of the next one beyond
    (``far`` is ``near`` where there is none): what the route maximum falls back on."""

    label: str
    near: np.ndarray = dataclasses.field(repr=False)
    far: np.ndarray = dataclasses.field(repr=False)

    def __str__(self) -> str:
        return self.label


def reparameterized(model: RoverModel, wheel: str) -> RoverModel:
    """``model`` with ``wheel``'s path position as the coordinate that parameterizes the
    crossing (the same states; at rest the same μ_req), built once and kept on the model."""
    if wheel == model.rover.reference_wheel:
        return model
    cache = model.__dict__.setdefault("_by_wheel", {})
    if wheel not in cache:
        cache[wheel] = RoverModel(dataclasses.replace(model.rover, reference_wheel=wheel),
                                  model.terrain, exact=model.exact)
    return cache[wheel]


def march_through_dead_points(m: RoverModel, th: np.ndarray, xs: np.ndarray,
                              c0: np.ndarray | None) -> list[tuple[int, list[np.ndarray]]]:
    """The states of a quasi-static crossing whose reference wheel has dead points.

    The linkage is marched by one wheel's path position at a time, in steps of the route's
    spacing: the reference wheel's first; where the wheel marching it cannot advance (a
    dead point), a wheel that moves forward there takes over (the fastest that can take a
    step). The crossing ends when the reference wheel reaches the end of its route; it takes
    over again wherever it moves forward and can step.

    Parameters
    ----------
    m : RoverModel
    th : ndarray
        Parameter values.
    xs : ndarray
        The reference positions of the route, m (their spacing is the step; the last, its end).
    c0 : ndarray or None
        Warm start of the first assembly.

    Returns
    -------
    list of (int, list of ndarray)
        The segments in march order: the index of the wheel that marched it and its states;
        a segment after the first starts at the last state of the one before.

    Raises
    ------
    AssemblyError
        Where no wheel can move on (the linkage is stuck), or after 20 states per route
        sample without the reference wheel reaching the end.
    """
    names = m.rover.wheel_names
    ref0 = m.rover.ref_index
    h = float(xs[1] - xs[0])
    end = float(xs[-1])
    p = ref0
    c = m.kin.assemble(float(xs[0]), th, c0)
    segments: list[tuple[int, list[np.ndarray]]] = [(p, [c])]
    max_states = 20 * len(xs)
    count = 1
    while c[ref0] < end:
        raise_if_interrupted()
        G = reparameterized(m, names[p]).kin.rates(c, th) if p != ref0 else None
        if G is not None and G[ref0] > 0.2 * G[p]:
            # The reference wheel moves forward again, well clear of its dead point (at a
            # fifth of the marching wheel's pace or more): it takes over when it can step.
            try:
                nxt = m.kin._advance(c, float(c[ref0]), min(float(c[ref0]) + h, end), th)
            except AssemblyError:
                pass
            else:
                p = ref0
                segments.append((p, [c]))
                c = nxt
                segments[-1][1].append(c)
                count += 1
                continue
        mp = reparameterized(m, names[p])
        target = c[p] + h
        if p == ref0:
            target = min(target, end)
        try:
            c = mp.kin._advance(c, float(c[p]), float(target), th)
        except AssemblyError:
            # The others, fastest first by the rates on this side (past a kink of a path the
            # order may change: each is tried for one step).
            G = mp.kin.rates(c, th)[: m.nw]
            # Only wheels moving forward: marching one that moves back would turn round.
            for q in sorted((j for j in range(m.nw) if j != p and G[j] > 0),
                            key=lambda j: -G[j]):
                mq = reparameterized(m, names[q])
                try:
                    nxt = mq.kin._advance(c, float(c[q]), float(c[q] + h), th)
                except AssemblyError:
                    continue
                p = q
                segments.append((p, [c]))
                c = nxt
                break
            else:
                raise  # no wheel can move on: the linkage is stuck here
        segments[-1][1].append(c)
        count += 1
        if count > max_states:
            raise AssemblyError("march", float(c[ref0]), f"{max_states} states without the "
                                "reference wheel reaching the end of its route",
                                source=m.rover.source, ref_name=m.kin.position_name)
    return segments


def with_kink_states(m: RoverModel, th: np.ndarray, xs: np.ndarray, C: np.ndarray,
                     first: int = 0
                 ) -> tuple[np.ndarray, np.ndarray, list[str], list[SkippedKink]]:
    """States ``C[first:]`` (reference positions ``xs``) with the one-sided states of every
    kink crossed along ``C`` merged in, in route order: positions, states, kinds, skipped."""
    extra_s, extra_c, extra_k, skipped = _kink_states(m, th, xs, C)
    S, CC = xs[first:], C[first:]
    kinds = ["sample"] * len(S)
    if extra_s:
        S = np.concatenate([S, extra_s])
        CC = np.vstack([CC, np.array(extra_c)])
        kinds += extra_k
        order = np.argsort(S, kind="stable")
        S, CC, kinds = S[order], CC[order], [kinds[i] for i in order]
    return S, CC, kinds, skipped


def _kink_states(m: RoverModel, th: np.ndarray, xs: np.ndarray, C: np.ndarray
                 ) -> tuple[list[float], list[np.ndarray], list[str], list[SkippedKink]]:
    """States with a wheel just before and just after each kink of the path it crosses (and
    those that could not be placed, with the samples a route maximum falls back on)."""
    path = m.kin.path
    kinks = getattr(path, "s_kink", np.empty(0))
    kin = m.kin
    out_s: list[float] = []
    out_c: list[np.ndarray] = []
    out_k: list[str] = []
    skipped: list[SkippedKink] = []
    names = m.rover.wheel_names
    for j in range(m.nw):
        cj = C[:, j]
        for k, sk in enumerate(kinks):
            hits = np.flatnonzero((cj[:-1] - sk) * (cj[1:] - sk) <= 0)
            for i in hits[:1]:
                for side, tgt in (("before", sk - KINK_EPS), ("after", sk + KINK_EPS)):
                    try:
                        s, c = _place(kin, th, xs[i], C[i], j, tgt)
                    except AssemblyError:
                        # The samples on its side: i, i−1 before the kink; i+1, i+2 after.
                        a, f = (i, i - 1) if side == "before" else (i + 1, i + 2)
                        f = a if not 0 <= f < len(xs) else f
                        skipped.append(SkippedKink(f"{names[j]} {side} kink {k + 1}",
                                                   C[a], C[f]))
                        continue
                    if xs[0] <= s <= xs[-1]:
                        out_s.append(s)
                        out_c.append(c)
                        out_k.append(f"{names[j]} {side} kink {k + 1}")
    return out_s, out_c, out_k, skipped


def _place(kin: Any, th: np.ndarray, s0: float, c0: np.ndarray, j: int, target: float
           ) -> tuple[float, np.ndarray]:
    """The state with wheel j's path parameter at ``target``, by Newton on the reference
    position (dc_j/ds from the rates)."""
    s, c = s0, c0.copy()
    ref = kin.ref
    for _ in range(30):
        c = kin.assemble(s, th, c)
        err = c[j] - target
        if abs(err) < 1e-13 * max(1.0, abs(target)):
            return s, c
        G = kin.rates(c, th)
        ratio = G[j] / G[ref]
        if not np.isfinite(ratio) or abs(ratio) < 1e-12:
            break
        ds = -err / ratio
        s += ds
        c = c + G / G[ref] * ds
    if abs(c[j] - target) < 1e-10:
        return s, c
    raise AssemblyError(f"wheel {j} at its kink", s, "Newton on the reference position")


__all__ = ["KINK_EPS", "SkippedKink", "march_through_dead_points", "reparameterized",
           "with_kink_states"]
