"""The rigid links of a planar rover description (docs/model.md §13, §19): what the 3D export
duplicates per side, and what the side-slope statics lets move on one side only.

:func:`rigid_links` groups the description's points into links, one per body angle, each
pivoting on its parent; :func:`mark_sides` says which of them the export duplicates, one per
side (:mod:`rover_opt.export.mjcf`'s rules); :func:`link_segments` lists the drawn segments
that lie on a link. Nothing here writes XML.
"""

from __future__ import annotations

from dataclasses import dataclass

from rover_opt.core.errors import ConfigError
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.dynamics import RoverModel


@dataclass
class Link:
    """One rigid link: the points and wheels that turn with one body angle.

    Attributes
    ----------
    angle : str
        The body angle that turns it (its name in the description).
    parent : str or None
        The parent link's key (None for the root link).
    pivot : str
        The point it pivots about on its parent (the root: the root wheel's centre).
    points : list of str
        Its points, the pivot first.
    wheels : list of int
        Indices of the planar wheels whose centre it carries.
    sided : bool
        One per side in 3D (set by :func:`mark_sides`).
    children : list of str or None
        Keys of the links hanging from it (set by :func:`rigid_links`).
    """

    angle: str
    parent: str | None
    pivot: str
    points: list
    wheels: list
    sided: bool = False
    children: list | None = None


def rigid_links(model: RoverModel) -> tuple[dict[str, Link], dict[str, str], dict[str, set]]:
    """The rigid links of the description: each angle's link, where it pivots on its parent,
    and the home link of every point.

    Parameters
    ----------
    model : RoverModel
        The rover (its description's points, angles and wheels).

    Returns
    -------
    links : dict
        Link key (its angle) → :class:`Link`, the root wheel's carrier first.
    home : dict
        Point → the link it was placed on.
    owners : dict
        Point → every link it is rigid with (a pivot is on its parent and its child).

    Raises
    ------
    ConfigError
        A point that no link carries, an angle turning two links, or a wheel whose centre is
        not on its carrier's link.
    """
    R = model.rover
    src = R.source
    root_w = R.wheels[R.root_index]
    links: dict[str, Link] = {root_w.carrier: Link(root_w.carrier, None, root_w.centre,
                                                     [root_w.centre], [])}
    home: dict[str, str] = {root_w.centre: root_w.carrier}
    owners: dict[str, set] = {root_w.centre: {root_w.carrier}}

    def place(p: str) -> str:
        if p in home:
            return home[p]
        d = R.points[p]
        if d.mid:
            a, b = (place(q) for q in d.mid)
            common = owners[d.mid[0]] & owners[d.mid[1]]
            if not common:
                raise ConfigError(src, f"points.{p}", "export-mujoco: the midpoint of points on "
                                  "two different links has no link to ride on")
            h = a if a in common else (b if b in common else sorted(common)[0])
        elif d.angle is None:
            raise ConfigError(src, f"points.{p}", "export-mujoco: a point without an angle (a "
                              "world offset) is not rigid with any link")
        else:
            place(d.base)
            same = [o for o in owners[d.base] if links[o].angle == d.angle]
            if same:
                h = same[0]
            else:
                if d.angle in links:
                    raise ConfigError(src, f"points.{p}", f"export-mujoco: angle {d.angle} turns "
                                      f"two links (pivots {links[d.angle].pivot} and {d.base}); "
                                      "give each link its own angle")
                links[d.angle] = Link(d.angle, home[d.base], d.base, [d.base], [])
                owners[d.base].add(d.angle)
                h = d.angle
        home[p] = h
        owners.setdefault(p, set()).add(h)
        if p not in links[h].points:
            links[h].points.append(p)
        return h

    for p in R.points:
        place(p)
    for j, w in enumerate(R.wheels):
        h = home[w.centre]
        if links[h].angle != w.carrier:
            raise ConfigError(src, f"wheels[{j}].carrier", f"export-mujoco: wheel {w.name}'s "
                              f"centre {w.centre} is on the link of angle {links[h].angle}, not "
                              f"on its carrier {w.carrier}")
        links[h].wheels.append(j)
    for lk in links.values():
        lk.children = [k for k, o in links.items() if o.parent == lk.angle]
    return links, home, owners


def mark_sides(model: RoverModel, links: dict[str, Link], root: str) -> None:
    """Set :attr:`Link.sided`: a link other than the root is one per side when a wheel
    standing for two physical wheels hangs from it or a link below it, or its parent is.

    Parameters
    ----------
    model : RoverModel
    links : dict
        Of :func:`rigid_links` (changed in place).
    root : str
        The root link's key.

    Raises
    ------
    ConfigError
        A wheel standing for more than two physical wheels, or one of ``count`` 1 on a sided
        link.
    """
    R = model.rover

    def has_pair(k: str) -> bool:
        lk = links[k]
        return any(R.wheels[j].count == 2 for j in lk.wheels) or any(
            has_pair(c) for c in lk.children)

    def mark(k: str, parent_sided: bool) -> None:
        lk = links[k]
        lk.sided = k != root and (parent_sided or has_pair(k))
        for c in lk.children:
            mark(c, lk.sided)

    mark(root, False)
    for lk in links.values():
        for j in lk.wheels:
            w = R.wheels[j]
            if w.count > 2:
                raise ConfigError(R.source, f"wheels[{j}].count", f"export-mujoco: {w.name} "
                                  f"stands for {w.count} physical wheels; a 3D export places "
                                  "one (middle) or two (left and right)")
            if lk.sided and w.count != 2:
                raise ConfigError(R.source, f"wheels[{j}].count", f"export-mujoco: {w.name} "
                                  f"is one wheel on the link of {lk.angle}, which is one per "
                                  "side: give it count 2, or hang it from a central link")



def link_segments(R: RoverDescription, owners: dict[str, set], k: str
                  ) -> list[tuple[str, str]]:
    """The description's drawn segments that lie on one link.

    Parameters
    ----------
    R : RoverDescription
        The description (its ``links``: polylines of point names).
    owners : dict
        Of :func:`rigid_links`.
    k : str
        The link's key.

    Returns
    -------
    list of (str, str)
        Segments with both ends rigid with link ``k``.
    """
    out = []
    for ln in R.links:
        for a, b in zip(ln[:-1], ln[1:], strict=True):
            if k in owners.get(a, set()) and k in owners.get(b, set()):
                out.append((a, b))
    return out

