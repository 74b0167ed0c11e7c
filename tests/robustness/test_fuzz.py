"""Fuzz the input files: every mutation of a shipped rover, terrain or study is either refused
with one line naming the mutated file (exit 2), or, if it is valid by construction, accepted.

The cases are generated from ``SEED`` at collection time, so a failing case id reproduces.
Each mutation is labelled by how it was made, not by running the code under test:

- *refuse*: non-numbers, NaN, inf, booleans, lists and mappings where a number is wanted;
  zero or negative masses, inertias, stiffness, lengths listed as positive; values beyond the
  limits; fractional integers; unknown and missing keys; broken references; bad expressions;
  negative physical expressions; duplicate keys (as raw text); non-UTF-8 bytes; deep
  nesting; top speed below the drive speed; routes too long; corners rounder
  than their step; empty or fixed designs; bad study paths; a study naming a refused rover or
  terrain.
- *valid*: ±1 % scaling of a length, mass or bound, a small shift, reordered mappings, added
  comments, equivalent expressions (``(l2)*1``), exponent floats (``3.5e-01``), an integral
  float for an integer, an explicit route, a study naming a valid mutated rover or terrain.
- *hidden* (issue 26): values within the documented limits that took minutes, passed silently
  or failed inside; see ``HIDDEN_KINDS``.

Rovers and terrains go through ``inspect`` (a terrain with the reference CEDRA rover),
studies through ``check``; both in-process. A few cases also run as real subprocesses.
"""

from __future__ import annotations

import copy
import math
import os
import random
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from rover_opt.cli import main
from tests.common import ROOT

SEED = 20_445  # the tester's 445 files
N_ROVER, N_TERRAIN, N_STUDY = 110, 80, 110
VALID_SHARE = 0.3  # of each kind; the rest must be refused

ROVERS = {"cedra": ROOT / "configs" / "cedra.yaml",
          "cedra_built": ROOT / "configs" / "cedra_built.yaml",
          "rocker_bogie": ROOT / "configs" / "rocker_bogie.yaml",
          "six_wheeler": ROOT / "configs" / "six_wheeler.yaml"}
TERRAINS = {"bump": ROOT / "configs" / "bump.yaml",
            "two_bumps": ROOT / "configs" / "two_bumps.yaml"}
# Studies of one terrain (a course's terrains have their own table of refusals in
# test_courses.py).
STUDIES = {p.stem: p for p in sorted((ROOT / "studies").glob("*.yaml"))
           if "objective" in (d := yaml.safe_load(p.read_text())) and "terrains" not in d}
# x2 inside the route, near its start (inspect marches there from the start in 2 mm steps).
X2 = {"cedra": -1.5, "cedra_built": -1.5, "rocker_bogie": -1.4, "six_wheeler": -1.5}
STUDY_ROVER = {name: Path(yaml.safe_load(p.read_text())["rover"]).stem
               for name, p in STUDIES.items()}

BAD_VALUES = [math.nan, math.inf, -math.inf, "abc", "", True, False, None, [1.0], {"v": 1.0},
              "1/0"]
BAD_EXPRS = ["1/0", "({e})/0", "10**10**10", "({e}) % 1", "({e}) if ({e}) else 0", "({e}) < 1",
             "'{e}'", "({e})(", "abs({e})", "({e}).real", "[{e}]", "({e}) // 1", "({e}) ^ 2",
             "(-1)**0.5", "1e308*1e308", "undefined_name", "", "({e}) and 1", "lambda: 1",
             "({e}) @ ({e})", "1j", "not ({e})", "({e})" + " + 0" * 70, "__import__('os')"]
NEGATIVE_EXPRS = ["-({e})", "({e}) - 1e6", "0*({e})", "({e}) - ({e})"]
EQUIVALENT_EXPRS = ["({e})*1", "1*({e})", "({e}) + 0", "+({e})", "({e})/1", "--({e})",
                    "({e})**1"]


@dataclass
class Case:
    """One generated input: files (name → bytes with @ROOT@ / @TMP@ placeholders) and how to
    run it."""

    id: str
    expect: str                 # "refuse" or "valid"
    command: list[str]          # argv with {name} placeholders for the files
    files: dict[str, bytes] = field(default_factory=dict)
    mutated: str = ""           # the file (name) a refusal must name


# ---- helpers on nested data -----------------------------------------------------------------

def get(d, path):
    for k in path:
        d = d[k]
    return d


def put(d, path, v):
    for k in path[:-1]:  # a study without that constraint gets it
        d = d.setdefault(k, {}) if isinstance(d, dict) else d[k]
    d[path[-1]] = v


def dump(d) -> bytes:
    return yaml.safe_dump(d, sort_keys=False, allow_unicode=True).encode()


def key_str(path) -> str:
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out


def scalar_lines(text: str) -> list[int]:
    """Indices of block-mapping lines ``key: scalar`` (no flow collection, no empty value)."""
    out = []
    for i, ln in enumerate(text.splitlines()):
        m = re.match(r"^(\s*)([A-Za-z_]\w*): (?!\s*[#{\[])(\S.*)$", ln)
        if m:
            out.append(i)
    return out


# ---- raw-text mutations, shared by every kind of file ----------------------------------------

def text_refusal(rng: random.Random, text: str) -> tuple[str, bytes]:
    lines = text.splitlines(keepends=True)
    kind = rng.choice(["duplicate_line", "duplicate_flow", "non_utf8", "deep"])
    if kind == "duplicate_flow":
        flows = [i for i, ln in enumerate(lines) if re.search(r"\{\s*\w+: [^,{}]+,", ln)]
        if not flows:
            kind = "duplicate_line"
        else:
            i = rng.choice(flows)
            m = re.search(r"\{\s*(\w+): ([^,{}]+),", lines[i])
            lines[i] = lines[i][:m.end()] + f" {m.group(1)}: {m.group(2)}," + lines[i][m.end():]
            return f"dupflow-{m.group(1)}", "".join(lines).encode()
    if kind == "duplicate_line":
        i = rng.choice(scalar_lines(text))
        m = re.match(r"^(\s*)(\w+): ", lines[i])
        lines.insert(i + rng.choice([0, 1]), f"{m.group(1)}{m.group(2)}: 0.5\n")
        return f"dup-{m.group(2)}", "".join(lines).encode()
    if kind == "non_utf8":
        data = text.encode()
        at = rng.randrange(len(data))
        junk = rng.choice([b"\xff", b"\xe9", b"\xc3\x28", b"\x80abc", b"\xfe\xff"])
        return "nonutf8", data[:at] + junk + data[at:]
    i = rng.choice(scalar_lines(text))
    m = re.match(r"^(\s*\w+): ", lines[i])
    n = rng.choice([51, 60, 500, 5000])
    opener, closer = rng.choice([("[", "]"), ("{a: ", "}")])
    lines[i] = f"{m.group(1)}: {opener * n}1{closer * n}\n"
    return f"deep{n}", "".join(lines).encode()


def text_valid(rng: random.Random, text: str) -> tuple[str, bytes]:
    lines = text.splitlines(keepends=True)
    floats = [i for i in scalar_lines(text)
              if re.match(r"^\s*\w+: -?\d+\.\d+\s*(#.*)?$", lines[i].rstrip("\n"))]
    if floats and rng.random() < 0.5:
        i = rng.choice(floats)
        m = re.match(r"^(\s*\w+: )(-?\d+\.\d+)(.*)$", lines[i].rstrip("\n"))
        lines[i] = f"{m.group(1)}{float(m.group(2)):.15e}{m.group(3)}\n"
        return "expfloat", "".join(lines).encode()
    tops = [i for i, ln in enumerate(lines) if re.match(r"^[A-Za-z_]\w*:", ln)]
    i = rng.choice(tops)
    lines.insert(i, f"# fuzz comment {rng.randrange(1000)}: not a key\n")
    return "comment", "".join(lines).encode()


# ---- rovers ------------------------------------------------------------------------------------

def rover_catalogue(d: dict):
    """Numeric fields with their rule, expression fields (physical or not), by construction
    from the file: a parameter is positive when listed under ``positive`` or used directly as a
    radius, mass, inertia, stiffness or free length."""
    physical = set(d.get("positive", []))
    w = d["wheel"]
    physical |= {w["radius"], w["mass"], w["inertia"]}
    for b in d["bodies"].values():
        physical |= {b["mass"], b["inertia"]}
    for s in d.get("springs", []) or []:
        physical |= {s["stiffness"], s["free_length"]}
    nums = [(("parameters", p), "pos" if p in physical else "any") for p in d["parameters"]]
    nums += [(("angles", a), "any") for a in d["angles"]]
    for i, wh in enumerate(d["wheels"]):
        nums.append((("wheels", i, "x_guess"), "any"))
        if "count" in wh:
            nums.append((("wheels", i, "count"), "int1"))
    nums += [(("motors", k), "nonneg" if k in ("friction_torque", "viscous_friction") else "pos")
             for k in d["motors"]]
    nums += [(("ground", k), "pos" if k == "mu" else "nonneg") for k in d["ground"]]
    nums += [(("drive", k), "nonneg" if k == "ki" else "pos") for k in d["drive"]]
    exprs = [(("points", n, 2, j), False) for n, p in d["points"].items()
             if isinstance(p, list) for j in (0, 1)]
    exprs += [(("wheel", k), True) for k in ("mass", "inertia")]
    exprs += [(("bodies", b, k), True) for b in d["bodies"] for k in ("mass", "inertia")]
    exprs += [(("springs", i, k), True) for i in range(len(d.get("springs", []) or []))
              for k in ("stiffness", "free_length")]
    return nums, exprs


def mutate_rover(rng: random.Random, base: str, valid: bool) -> tuple[str, bytes]:
    text = ROVERS[base].read_text()
    d = yaml.safe_load(text)
    nums, exprs = rover_catalogue(d)
    if valid:
        kind = rng.choice(["scale", "scale", "reorder", "text", "equivalent"])
        if kind == "scale":
            p = rng.choice([k for k in d["parameters"]])
            d["parameters"][p] *= 1 + rng.uniform(-0.01, 0.01)
            return f"scale-{p}", dump(d)
        if kind == "reorder":
            path = rng.choice([(), ("parameters",), ("points",), ("bodies",), ("motors",)])
            m = get(d, path)
            items = list(m.items())[::-1]
            m.clear()
            m.update(items)
            return f"reorder-{key_str(path) or 'top'}", dump(d)
        if kind == "text":
            return text_valid(rng, text)
        # Equivalent expressions; not a spring stiffness: `inspect` reads it with float()
        # (see the report: that is cli.py's to fix).
        path, _ = rng.choice([e for e in exprs if e[0][-1] != "stiffness"])
        put(d, path, rng.choice(EQUIVALENT_EXPRS).format(e=get(d, path)))
        return f"equiv-{key_str(path)}", dump(d)

    kind = rng.choice(["bad_value", "bad_value", "nonpositive", "nonpositive", "absurd",
                       "top_below_speed", "fraction", "unknown_key", "missing_key", "bad_expr",
                       "bad_expr", "negative_physical", "positive_list", "bad_ref",
                       "section_type", "text", "text"])
    if kind == "bad_value":
        path, _ = rng.choice(nums)
        put(d, path, copy.deepcopy(rng.choice(BAD_VALUES)))
    elif kind == "nonpositive":
        path, rule = rng.choice([n for n in nums if n[1] != "any"])
        v = get(d, path)
        put(d, path, rng.choice([-1, 0] if rule == "int1" else
                                [-abs(v) - 1e-3, -1e-9, -1e6] if rule == "nonneg" else
                                [0, -abs(v), -1e-9, -1e6]))
    elif kind == "absurd":
        choices = [(("parameters", d["wheel"]["radius"]), [10.5, 1e3, 1e12, 1e-4, 1e-300]),
                   (("parameters", rng.choice(list(d["parameters"]))), [1.1e6, -1e300, 1e300]),
                   (("motors", rng.choice(list(d["motors"]))), [1.1e6, 1e300]),
                   (("wheels", rng.randrange(len(d["wheels"])), "x_guess"), [20.5, -25.0, 1e6]),
                   (("drive", "speed"), [150.0, 1e5]), (("drive", "top_speed"), [150.0, 1e9])]
        if any("count" in w for w in d["wheels"]):
            i = next(i for i, w in enumerate(d["wheels"]) if "count" in w)
            choices.append((("wheels", i, "count"), [11, 1000]))
        path, vals = rng.choice(choices)
        put(d, path, rng.choice(vals))
    elif kind == "top_below_speed":
        d["drive"]["top_speed"] = d["drive"]["speed"] * rng.choice([0.5, 0.99, 0.0001])
        path = ("drive", "top_speed")
    elif kind == "fraction":
        i = rng.randrange(len(d["wheels"]))
        path = ("wheels", i, "count")
        put(d, path, rng.choice([1.5, 2.5, 0.5, 1.000001]))
    elif kind == "unknown_key":
        path = rng.choice([(), ("wheel",), ("wheels", rng.randrange(len(d["wheels"]))),
                           ("bodies", rng.choice(list(d["bodies"]))), ("motors",), ("ground",),
                           ("drive",)] + ([("checks",)] if "checks" in d else [])
                          + ([("springs", 0)] if d.get("springs") else []))
        get(d, path)[rng.choice(["colour", "Mass", "l1 "])] = 1.0
    elif kind == "missing_key":
        path = rng.choice(
            [(k,) for k in ("parameters", "angles", "root", "reference_wheel", "wheel",
                            "wheels", "points", "bodies", "motors", "ground", "drive")]
            + [("wheels", rng.randrange(len(d["wheels"])), k) for k in ("name", "centre",
                                                                         "carrier")]
            + [("bodies", rng.choice(list(d["bodies"])), k) for k in ("angle", "mass",
                                                                       "inertia", "com")]
            + [("wheel", k) for k in ("radius", "mass", "inertia")]
            + [("motors", k) for k in d["motors"]] + [("ground", "mu"), ("drive", "speed"),
                                                       ("drive", "top_speed")])
        del get(d, path[:-1])[path[-1]]
    elif kind == "bad_expr":
        path, _ = rng.choice(exprs)
        put(d, path, rng.choice(BAD_EXPRS).format(e=get(d, path)))
    elif kind == "negative_physical":
        path, _ = rng.choice([e for e in exprs if e[1]])
        put(d, path, rng.choice(NEGATIVE_EXPRS).format(e=get(d, path)))
    elif kind == "positive_list":
        path = ("positive",)
        d["positive"] = rng.choice([d["positive"][0], 5, {"a": 1}, d["positive"] + ["nope"],
                                    d["positive"] + [["l1"]]])
    elif kind == "bad_ref":
        path, v = rng.choice([
            (("wheels", rng.randrange(len(d["wheels"])), "carrier"), rng.choice(
                ["chassis", ["psi"], 5])),
            (("bodies", rng.choice(list(d["bodies"])), "com"), rng.choice(["nowhere", [1]])),
            (("root",), "w9"), (("reference_wheel",), ["w2"]), (("wheel", "radius"), "R9"),
            (("points", rng.choice([n for n, p in d["points"].items() if isinstance(p, list)]),
              0), rng.choice(["Nowhere", None, {"a": 1}]))])
        put(d, path, v)
    elif kind == "section_type":
        path = (rng.choice(["wheels", "points", "bodies", "springs", "links", "parameters",
                            "angles", "motors"]),)
        put(d, path, rng.choice(["w1", 5, [], [1, 2]] if path[0] not in ("wheels", "springs",
                                                                         "links")
                                else ["w1", 5, {"a": 1}]))
    else:
        return text_refusal(rng, text)
    return f"{kind}-{key_str(path) or 'top'}", dump(d)


# ---- terrains ---------------------------------------------------------------------------------

def mutate_terrain(rng: random.Random, base: str, valid: bool) -> tuple[str, bytes]:
    text = TERRAINS[base].read_text()
    d = yaml.safe_load(text)
    n = len(d["features"])
    i = rng.randrange(n)
    f = d["features"][i]
    if valid:
        kind = rng.choice(["scale", "shift", "reorder", "text", "route", "name"])
        if kind == "scale":
            k = rng.choice(["height", "width"])
            f[k] *= 1 + rng.uniform(-0.01, 0.01)
            return f"scale-features[{i}].{k}", dump(d)
        if kind == "shift":
            f["centre"] += rng.uniform(-0.01, 0.01)
            return f"shift-features[{i}].centre", dump(d)
        if kind == "reorder":
            d["features"][i] = dict(list(f.items())[::-1])
            return f"reorder-features[{i}]", dump(d)
        if kind == "route":
            d["route"] = {"start": -1.9, "end": 1.5 if base == "bump" else 3.4}
            return "route", dump(d)
        if kind == "name":
            d["name"] = f"{base} v2"
            return "name", dump(d)
        return text_valid(rng, text)

    kind = rng.choice(["bad_value", "bad_value", "width", "absurd", "absurd", "route", "route",
                       "wide", "unknown_key", "missing_key", "type",
                       "features_type", "too_many", "text", "text"])
    path: tuple = ("features", i)
    if kind == "bad_value":
        k = rng.choice(["height", "width", "centre"])
        path += (k,)
        f[k] = copy.deepcopy(rng.choice([v for v in BAD_VALUES if v != ""] + ["0.1m"]))
    elif kind == "width":
        path += ("width",)
        f["width"] = rng.choice([0, -f["width"], -1e-9])
    elif kind == "absurd":
        k, vals = rng.choice([("height", [10.5, -10.5, 1e3, -1e9]),
                              ("width", [100.5, 1e9, 5e-7, 1e-12]),
                              ("centre", [1000.5, -1000.5, 1e9, -1e300])])
        path += (k,)
        f[k] = rng.choice(vals)
    elif kind == "route":
        path = ("route",)
        d["route"] = rng.choice([{"start": -1e9, "end": 1.0}, {"start": -1.0, "end": 1e9},
                                 {"start": 1.0, "end": -1.0}, {"start": 0.5, "end": 0.5},
                                 {"start": -60.0, "end": 60.0}, {"start": -999.0, "end": 999.0},
                                 {"start": math.nan, "end": 1.0}, {"start": "-1", "end": 1.0},
                                 {"start": -1.0}, {"start": -1.0, "end": 1.0, "step": 0.1},
                                 [-1.0, 1.0], "-1..1"])
    elif kind == "wide":
        # The default route spans the features: one far away makes it longer than 100 m.
        path = ("features",)
        far = dict(f, centre=rng.choice([-1, 1]) * rng.uniform(110.0, 999.0))
        d["features"].append(far)
    elif kind == "unknown_key":
        path = rng.choice([(), ("features", i)])
        get(d, path)[rng.choice(["colour", "Height", "step"])] = 1.0
    elif kind == "missing_key":
        k = rng.choice(["height", "width", "type"])
        path += (k,)
        del f[k]
    elif kind == "type":
        path += ("type",)
        f["type"] = rng.choice(["cliff", "Bump", 5, None, ["bump"]])
    elif kind == "features_type":
        path = ("features",)
        d["features"] = rng.choice(["bump", 5, {"type": "bump"}])
    elif kind == "too_many":
        path = ("features",)
        d["features"] = [dict(f, centre=0.01 * k) for k in range(rng.choice([51, 200]))]
    else:
        return text_refusal(rng, text)
    return f"{kind}-{key_str(path) or 'top'}", dump(d)


# ---- studies ----------------------------------------------------------------------------------

def study_text(name: str) -> str:
    """The shipped study with its rover and terrain as absolute paths (placeholders)."""
    text = STUDIES[name].read_text()
    text = re.sub(r"(?m)^rover: \.\./(\S+)", r"rover: '@ROOT@/\1'", text)
    return re.sub(r"(?m)^terrain: \.\./(\S+)", r"terrain: '@ROOT@/\1'", text)


def mutate_study(rng: random.Random, base: str, valid: bool, cid: str
                 ) -> tuple[str, dict[str, bytes], str]:
    """Returns (label, files, the mutated file's name)."""
    text = study_text(base)
    d = yaml.safe_load(text)
    sname = f"{cid}-study.yaml"
    design = d["design"]
    var = rng.choice(list(design))
    if valid:
        kind = rng.choice(["scale", "integral", "bounds", "reorder", "text", "rover", "terrain",
                           "quick", "name"])
        if kind == "scale":
            k = rng.choice(["speed", "route_margin"])
            d[k] = d.get(k, 0.2 if k == "speed" else 0.15) * (1 + rng.uniform(-0.01, 0.01))
            return f"scale-{k}", {sname: dump(d)}, sname
        if kind == "integral":
            k = rng.choice(["nodes", "verify_factor"])
            d[k] = float(d[k])
            return f"integral-{k}", {sname: dump(d)}, sname
        if kind == "bounds":
            lo, hi = design[var]["lower"], design[var]["upper"]
            design[var] = {"lower": lo - 0.01 * abs(lo), "upper": hi + 0.01 * abs(hi)}
            return f"bounds-design.{var}", {sname: dump(d)}, sname
        if kind == "reorder":
            d = dict(list(d.items())[::-1])
            return "reorder-top", {sname: dump(d)}, sname
        if kind == "text":
            label, data = text_valid(rng, text)
            return label, {sname: data}, sname
        if kind == "quick":
            d["quick"]["nodes"] = 40
            return "quick-nodes", {sname: dump(d)}, sname
        if kind == "name":
            d["name"] = f"{d['name']} v2"
            return "name", {sname: dump(d)}, sname
        if kind == "rover":
            label, data = mutate_rover(rng, STUDY_ROVER[base], True)
            rname = f"{cid}-rover.yaml"
            d["rover"] = f"@TMP@/{rname}"
            return f"rover-{label}", {sname: dump(d), rname: data}, rname
        tb = rng.choice(list(TERRAINS))
        label, data = mutate_terrain(rng, tb, True)
        tname = f"{cid}-terrain.yaml"
        d["terrain"] = f"@TMP@/{tname}"
        return f"terrain-{label}", {sname: dump(d), tname: data}, tname

    kind = rng.choice(["bad_value", "bad_value", "nonpositive", "fraction", "absurd", "absurd",
                       "path", "path", "design", "design", "physical_bound", "unknown_key",
                       "missing_key", "flags", "rover", "rover", "terrain", "text", "text"])
    nums = [(("nodes",), "int"), (("verify_factor",), "int"), (("speed",), "pos"),
            (("route_margin",), "nonneg"), (("solver", "tol"), "pos"),
            (("solver", "max_iter"), "int"), (("quick", "nodes"), "int"),
            (("quick", "tol"), "pos"), (("quick", "backoff"), "nonneg"),
            (("quick", "max_iter"), "int"), (("design", var, "lower"), "any"),
            (("design", var, "upper"), "any"), (("design", var, "initial"), "any"),
            (("constraints", "clearance", "min"), "nonneg"),
            (("constraints", "friction", "mu"), "pos"),
            (("constraints", "envelope", "length"), "pos")]
    path: tuple = ()
    if kind == "bad_value":
        path, _ = rng.choice(nums)
        put(d, path, copy.deepcopy(rng.choice(BAD_VALUES)))
    elif kind == "nonpositive":
        path, rule = rng.choice([n for n in nums if n[1] in ("pos", "nonneg", "int")])
        put(d, path, rng.choice([-1e-3, -5.0] + ([] if rule == "nonneg" else [0])))
    elif kind == "fraction":
        path = rng.choice([p for p, r in nums if r == "int"])
        put(d, path, rng.choice([0.5, 50.5, 10.25, 100.000001]))
    elif kind == "absurd":
        path, vals = rng.choice([(("nodes",), [1001, 10**6, 10**12]),
                                 (("verify_factor",), [101, 10**4]),
                                 (("speed",), [100.5, 1e4, 3e8]),
                                 (("route_margin",), [10.5, 1e6, 1e300]),
                                 (("solver", "max_iter"), [10**6, 10**12]),
                                 (("quick", "nodes"), [1001, 10**9])])
        put(d, path, rng.choice(vals))
    elif kind == "path":
        path = (rng.choice(["rover", "terrain"]),)
        put(d, path, rng.choice([123, [f"@ROOT@/configs/{STUDY_ROVER[base]}.yaml"], "",
                                 "@ROOT@/configs", "@TMP@/nope.yaml", True, {"a": 1}, 0.5]
                                + ([None] if path[0] == "rover" else [])))
    elif kind == "design":
        path = ("design",)
        sub = rng.choice(["empty", "fixed", "unknown", "swap", "outside", "spec_type"])
        if sub in ("empty", "fixed") and isinstance(d.get("speed"), dict):
            d["speed"] = 0.2  # a free speed profile alone is something to optimize
        if sub == "empty":
            d["design"] = rng.choice([{}, None, [], "l1"])
        elif sub == "fixed":
            for spec in design.values():
                spec["free"] = False
        elif sub == "unknown":
            design["l99"] = {"lower": 0.1, "upper": 0.2}
            path = ("design", "l99")
        elif sub == "swap":
            s = design[var]
            s["lower"], s["upper"] = s["upper"], s["lower"]
            path = ("design", var)
        elif sub == "outside":
            s = design[var]
            s["initial"] = s["upper"] + 0.1 * (s["upper"] - s["lower"]) + 1e-3
            path = ("design", var, "initial")
        else:
            design[var] = rng.choice([0.3, "free", [0.1, 0.2]])
            path = ("design", var)
        kind = f"design_{sub}"
    elif kind == "physical_bound":
        # A free variable that a mass, stiffness or the wheel radius is written with directly.
        p = rng.choice(["k", "r"] if base.startswith("cedra") else ["r", "m_body"])
        path = ("design", p, "lower")
        design[p] = {"upper": design.get(p, {}).get("upper", 1e3)}
        if rng.random() < 0.7:
            design[p]["lower"] = rng.choice([0, -1.0, -1e-9])
    elif kind == "unknown_key":
        path = rng.choice([(), ("design", var), ("constraints",), ("constraints", "clearance"),
                           ("solver",), ("quick",)])
        get(d, path)[rng.choice(["colour", "Nodes", "tolerance"])] = 1
        if path == ("constraints",):
            kind = "unknown_constraint"
    elif kind == "missing_key":
        path = (rng.choice(["rover", "objective", "design"]),)
        del d[path[0]]
    elif kind == "flags":
        path, v = rng.choice([(("constraints", "motor", "enabled"), rng.choice(["no", 1, None])),
                              (("constraints", "transmission", "min_deg"), 95.0),
                              (("solver", "backoff"), 0.6), (("quick", "backoff"), 0.5),
                              (("objective",), rng.choice(["speed", {"energy": -1.0},
                                                           {"energy": 0.0}, 5])),
                              (("constraints", "tip_over"), {"min": 1.0})])
        put(d, path, v)
    elif kind in ("rover", "terrain"):
        name = f"{cid}-{kind}.yaml"
        if kind == "rover":
            label, data = mutate_rover(rng, STUDY_ROVER[base], False)
        else:
            label, data = mutate_terrain(rng, rng.choice(list(TERRAINS)), False)
        d[kind] = f"@TMP@/{name}"
        return f"{kind}-{label}", {sname: dump(d), name: data}, name
    else:
        label, data = text_refusal(rng, text)
        return label, {sname: data}, sname
    return f"{kind}-{key_str(path) or 'top'}", {sname: dump(d)}, sname


# ---- the cases --------------------------------------------------------------------------------

def generate() -> list[Case]:
    rng = random.Random(SEED)
    cases: list[Case] = []

    def expect_of(i: int, n: int) -> str:
        return "valid" if i < round(VALID_SHARE * n) else "refuse"

    for i in range(N_ROVER):
        expect = expect_of(i, N_ROVER)
        base = rng.choice(list(ROVERS))
        cid = f"r{i:03d}"
        label, data = mutate_rover(rng, base, expect == "valid")
        name = f"{cid}-{base}.yaml"
        cases.append(Case(f"{cid}-{expect}-{base}-{label}", expect,
                          ["inspect", f"{{{name}}}", "--x2", str(X2[base])], {name: data}, name))
    for i in range(N_TERRAIN):
        expect = expect_of(i, N_TERRAIN)
        base = rng.choice(list(TERRAINS))
        cid = f"t{i:03d}"
        label, data = mutate_terrain(rng, base, expect == "valid")
        name = f"{cid}-{base}.yaml"
        cases.append(Case(f"{cid}-{expect}-{base}-{label}", expect,
                          ["inspect", str(ROVERS["cedra"]), "--terrain", f"{{{name}}}", "--x2",
                           str(X2["cedra"])], {name: data}, name))
    for i in range(N_STUDY):
        expect = expect_of(i, N_STUDY)
        base = rng.choice(list(STUDIES))
        cid = f"s{i:03d}"
        label, files, mutated = mutate_study(rng, base, expect == "valid", cid)
        cases.append(Case(f"{cid}-{expect}-{base}-{label}", expect,
                          ["check", f"{{{cid}-study.yaml}}"], files, mutated))
    return cases


CASES = generate()


def materialize(case: Case, tmp: Path) -> list[str]:
    for name, data in case.files.items():
        data = data.replace(b"@ROOT@", str(ROOT).encode()).replace(b"@TMP@", str(tmp).encode())
        (tmp / name).write_bytes(data)
    argv = []
    for a in case.command:
        for n in case.files:
            a = a.replace(f"{{{n}}}", str(tmp / n))
        argv.append(a)
    return argv


def test_the_cases_cover_both_labels_reproducibly():
    n_refuse = sum(c.expect == "refuse" for c in CASES)
    assert len(CASES) == N_ROVER + N_TERRAIN + N_STUDY and 180 <= n_refuse <= 230
    assert len({c.id for c in CASES}) == len(CASES)
    again = generate()
    assert [(c.id, c.files) for c in again] == [(c.id, c.files) for c in CASES]


# ---- the hidden-input trials' findings (issue 26) ----------------------------------------------
# Inputs within the documented limits that took minutes, were accepted silently or failed
# inside, each labelled by construction: refused are a least normal force above the weight's
# share of a wheel (m·g/n, the masses read from the file), a spring whose ends are one point,
# motors slower than the drive speed, three_d not a mapping, a smoothing too fine for the route
# (≤ 3e-5 m with a step over a path of metres), a sine shorter than r/20 and a mistyped first
# profile row; accepted are the same below their limits.

HIDDEN_SEED, N_HIDDEN = SEED + 26, 16
HIDDEN_KINDS = ["n_min_over", "n_min_under", "spring_one_point", "no_load_slow",
                "three_d_not_mapping", "smoothing_fine", "smoothing_ok", "sine_fine", "sine_ok",
                "profile_typo"]


def _weight(d: dict) -> float:
    """m·g of a rover file whose masses are parameter names or numbers, N."""
    def val(e):
        return float(d["parameters"][e] if isinstance(e, str) else e)
    count = sum(w.get("count", 1) for w in d["wheels"])
    return 9.81 * (sum(val(b["mass"]) for b in d["bodies"].values())
                   + count * val(d["wheel"]["mass"]))


def mutate_hidden(rng: random.Random, kind: str, cid: str) -> Case:
    if kind in ("n_min_over", "n_min_under", "spring_one_point", "no_load_slow",
                "three_d_not_mapping"):
        # Not cedra_built: its structure adds masses the file does not list.
        base = rng.choice(["cedra", "six_wheeler"] if kind == "spring_one_point"
                          else ["cedra", "rocker_bogie", "six_wheeler"])
        d = yaml.safe_load(ROVERS[base].read_text())
        if kind.startswith("n_min"):
            share = _weight(d) / len(d["wheels"])
            f = rng.uniform(1.05, 20.0) if kind == "n_min_over" else rng.uniform(0.2, 0.95)
            d["ground"]["N_min"] = round(f * share, 3)
        elif kind == "spring_one_point":
            sp = d["springs"][0]
            d["points"]["S_twin"] = copy.deepcopy(d["points"][sp["from"]])
            sp["to"] = "S_twin"
        elif kind == "no_load_slow":
            rate = d["drive"]["speed"] / d["parameters"][d["wheel"]["radius"]]
            d["motors"]["no_load_speed"] = round(rate * rng.uniform(0.1, 0.99), 4)
        else:
            d["three_d"] = copy.deepcopy(rng.choice([[], "", 0, [0.5], "track"]))
        name = f"{cid}-{base}.yaml"
        expect = "valid" if kind == "n_min_under" else "refuse"
        return Case(f"{cid}-{expect}-{base}-{kind}", expect,
                    ["inspect", f"{{{name}}}", "--x2", str(X2[base])], {name: dump(d)}, name)
    d = yaml.safe_load(TERRAINS["bump"].read_text())
    files: dict[str, bytes] = {}
    name = f"{cid}-bump.yaml"
    mutated = name
    if kind.startswith("smoothing"):
        d["features"].append({"type": "step", "height": 0.05, "at": 1.0})
        d["smoothing"] = float(f"{10 ** rng.uniform(-6, math.log10(3e-5)):.3g}"
                               if kind == "smoothing_fine" else f"{rng.uniform(5e-3, 0.05):.3g}")
    elif kind.startswith("sine"):
        lam = rng.uniform(1e-3, 0.0049) if kind == "sine_fine" else rng.uniform(0.006, 0.05)
        d["features"].append({"type": "sine", "amplitude": 0.002, "wavelength": round(lam, 5),
                              "from": 1.0, "to": 1.5})
    else:
        csv = f"{cid}-ground.csv"
        typo = rng.choice(["0.0,0.O", "O.0,0.0", "0,0.0.1", "0.0;1e", "-0.5,0.0x"])
        files[csv] = f"{typo}\n1.0,0.0\n2.0,0.05\n3.0,0.0\n".encode()
        d["profile"] = {"file": csv}
        mutated = csv
    files[name] = dump(d)
    expect = "valid" if kind.endswith("_ok") else "refuse"
    return Case(f"{cid}-{expect}-bump-{kind}", expect,
                ["inspect", str(ROVERS["cedra"]), "--terrain", f"{{{name}}}", "--x2",
                 str(X2["cedra"])], files, mutated)


def generate_hidden() -> list[Case]:
    rng = random.Random(HIDDEN_SEED)
    return [mutate_hidden(rng, HIDDEN_KINDS[i % len(HIDDEN_KINDS)], f"h{i:03d}")
            for i in range(N_HIDDEN)]


HIDDEN = generate_hidden()


def test_the_hidden_cases_are_reproducible():
    assert [(c.id, c.files) for c in generate_hidden()] == [(c.id, c.files) for c in HIDDEN]
    assert {c.id.split("-")[-1] for c in HIDDEN} == set(HIDDEN_KINDS)


@pytest.mark.parametrize("case", HIDDEN, ids=[c.id for c in HIDDEN])
def test_hidden_input(case, tmp_path, capsys):
    import time

    t0 = time.perf_counter()
    test_fuzzed_input(case, tmp_path, capsys)
    assert time.perf_counter() - t0 < 30  # seconds, not minutes


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_fuzzed_input(case, tmp_path, capsys):
    argv = materialize(case, tmp_path)
    code = main(argv)  # nothing may escape main: an exception fails the test with its traceback
    out, err = capsys.readouterr()
    if case.expect == "valid":
        assert code == 0, err
        return
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert 1 <= len(lines) <= 3 and "Traceback" not in err, err
    assert lines[0].startswith("rover-opt: error: "), err
    mutated = tmp_path / case.mutated
    assert str(mutated) in err or str(mutated.resolve()) in err, err


SUBPROCESS = [
    ("nonutf8", ["inspect", "{bad}", "--x2", "-1.5"],
     (ROOT / "configs" / "cedra.yaml").read_bytes().replace(b"Planar", b"Pl\xe4nar")),
    ("deep", ["check", "{bad}"], b"name: " + b"[" * 5000 + b"]" * 5000 + b"\n"),
    ("expression", ["inspect", "{bad}", "--x2", "-1.5"],
     (ROOT / "configs" / "cedra.yaml").read_bytes().replace(b"[l2, 0]", b"[10**10**10, 0]")),
    ("round_step", ["inspect", str(ROOT / "configs" / "cedra.yaml"), "--terrain", "{bad}",
                    "--x2", "0"],
     b"features:\n  - {type: step, height: 0.05, at: 0.3, corner_radius: 0.08}\n"),
]


@pytest.mark.parametrize("name,argv,data", SUBPROCESS, ids=[s[0] for s in SUBPROCESS])
def test_no_traceback_reaches_a_terminal(tmp_path, name, argv, data):
    bad = tmp_path / f"{name}.yaml"
    bad.write_bytes(data)
    argv = [a.format(bad=bad) for a in argv]
    res = subprocess.run([sys.executable, "-m", "rover_opt.cli", *argv], cwd=ROOT,
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert res.stderr.startswith(f"rover-opt: error: {bad}: "), res.stderr
