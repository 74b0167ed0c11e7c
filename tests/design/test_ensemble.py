"""Design for a class of ground (design.ensemble, study.out_of_sample): the profiles are
reproducible from their seeds and have the class's PSD; the statistics are the textbook ones
(Clopper–Pearson, Student's t, sorted CVaR); a study's CVaR epigraph equals the sorted CVaR
of its scenarios at the optimum and its mean the sample mean; fresh seeds never repeat
training seeds; bad ground classes are one-line errors."""

import json
import math

import numpy as np
import pytest

from rover_opt.core.errors import ConfigError
from rover_opt.design.ensemble import (
    clopper_pearson_lower,
    mean_over,
    parse_ground_class,
    sample_stats,
    sorted_cvar,
    t975,
)
from rover_opt.ground.features import ISO_CLASSES, ISO_N0
from tests.common import ROOT


def _gc(**kw):
    d = {"class": "D", "length": 2.0, "seeds": 4, **kw}
    d = {k: v for k, v in d.items() if v is not None}
    return parse_ground_class("s.yaml", d, lambda k, v: ROOT / v)


def test_profiles_are_reproducible_from_their_seeds_and_fresh_seeds_are_new():
    gc = _gc(fresh=12, first_seed=7, chance=0.7)
    x = np.linspace(-0.9, 0.9, 500)
    a, b = gc.terrain(7).heights(x), _gc(fresh=12, first_seed=7, chance=0.7).terrain(7).heights(x)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, gc.terrain(8).heights(x))
    assert gc.seeds == (7, 8, 9, 10) and len(gc.fresh) == 12
    assert not set(gc.seeds) & set(gc.fresh)
    assert [s.name for s in gc.scenarios()] == ["seed_7", "seed_8", "seed_9", "seed_10"]


def test_the_profiles_have_the_class_psd_within_sampling_error():
    """The mean periodogram of 200 seeds of class D over 2 m against ISO 8608's
    G_d(n) = G_d(n0)·(n/n0)^−2 from 4/L to half the shortest wave's frequency."""
    gc = _gc(length=2.0, seeds=1)
    L, n_pts = 2.0, 2048
    x = -1.0 + (np.arange(n_pts) + 0.5) * L / n_pts
    dx = L / n_pts
    P = np.zeros(n_pts // 2 + 1)
    seeds = range(200)
    for s in seeds:
        y = gc.terrain(s).heights(x)
        Y = np.fft.rfft(y - y.mean())
        P += 2 * dx / n_pts * np.abs(Y) ** 2  # one-sided PSD, m²/(cycles/m)
    P /= len(seeds)
    n = np.fft.rfftfreq(n_pts, dx)
    band = (n >= 4 / L) & (n <= 0.5 / 0.05)  # below half the shortest wave's frequency
    G = ISO_CLASSES["D"] * (n[band] / ISO_N0) ** -2
    ratio = P[band] / G
    # 200 seeds: each bin's mean periodogram is within ~±15 % (χ² with 400 d.o.f.); the
    # band's median within 5 %.
    assert np.median(ratio) == pytest.approx(1.0, abs=0.05)
    assert np.all((ratio > 0.7) & (ratio < 1.35))


def test_the_default_fresh_count_can_show_the_chance():
    assert len(_gc(seeds=2).fresh) == 14        # 0.05^(1/14) ≥ 0.8 > 0.05^(1/13)
    assert len(_gc(seeds=8).fresh) == 32        # 4·N
    assert len(_gc(seeds=2, chance=0.95).fresh) == 59


def test_clopper_pearson_against_its_closed_form_and_a_tail():
    for m in (1, 4, 16, 59):
        assert clopper_pearson_lower(m, m) == pytest.approx(0.05 ** (1 / m), rel=1e-12)
    assert clopper_pearson_lower(0, 10) == 0.0
    p = clopper_pearson_lower(8, 10)
    tail = sum(math.comb(10, j) * p**j * (1 - p) ** (10 - j) for j in range(8, 11))
    assert tail == pytest.approx(0.05, abs=1e-12) and p == pytest.approx(0.4931, abs=1e-4)


def test_t_quantiles_and_the_interval_of_the_mean():
    assert t975(1) == 12.706 and t975(30) == 2.042
    for df, t in ((40, 2.0211), (60, 2.0003), (120, 1.9799), (1000, 1.9623)):
        assert t975(df) == pytest.approx(t, abs=2e-4)
    s = sample_stats([1.0, 2.0, 3.0, float("nan")])
    assert s["n"] == 3 and s["not_finite"] == 1 and s["mean"] == 2.0 and s["std"] == 1.0
    assert s["ci95"] == pytest.approx([2 - 4.303 / 3**0.5, 2 + 4.303 / 3**0.5])


def test_the_mean_of_a_class_keeps_an_uncrossable_profile_and_counts_it():
    s = sample_stats([1.0, math.inf, 3.0, True, "x"])
    assert s["mean"] == math.inf and s["n"] == 2 and s["not_finite"] == 3
    m = mean_over({"a": {"e": 1.0, "ok": True}, "b": {"e": 3.0, "ok": False}})
    assert m["e"] == 2.0 and math.isnan(m["ok"])  # a flag is no number to average
    assert mean_over({"a": {"e": 1.0}, "b": {"e": math.inf}})["e"] == math.inf


def test_out_of_sample_counts_a_profile_it_cannot_cross_and_raises_on_bad_input():
    from rover_opt.core.errors import AssemblyError
    from rover_opt.design.study.out_of_sample import out_of_sample

    class M:
        feasible, violations = True, []

        def as_dict(self):
            return {"energy_J": 1.0}

    gc = _gc(seeds=1, fresh=4, chance=0.1)
    calls = []

    def rerun(terrain):
        calls.append(terrain.name)
        if len(calls) == 2:
            raise AssemblyError("loop", 0.1, "does not close")
        return M()

    oos = out_of_sample(gc, rerun)
    assert oos["feasible"] == 3 and oos["profiles"] == 4 and not oos["per_seed"]["3"]["feasible"]
    assert oos["chance_lower_bound"] == pytest.approx(clopper_pearson_lower(3, 4))

    def bad(terrain):
        raise ConfigError("t.yaml", "smoothing", "too fine")

    with pytest.raises(ConfigError, match="smoothing"):  # the study's to fix, not a failure
        out_of_sample(gc, bad)


def test_sorted_cvar():
    v = [1.0, 5.0, 3.0, 2.0]
    assert sorted_cvar(v, 0.5) == 4.0          # the worst two
    assert sorted_cvar(v, 1.0) == 2.75         # the mean
    assert sorted_cvar(v, 0.25) == 5.0         # the worst
    assert sorted_cvar(v, 0.375) == pytest.approx((5 + 0.5 * 3) / 1.5)


GROUND_ERRORS = [
    ({"seeds": 0}, r"ground_class\.seeds: must be an integer in \[1, 32\], got 0"),
    ({"seeds": 33}, r"ground_class\.seeds: must be an integer in \[1, 32\], got 33"),
    ({"class": "Z"}, r"ground_class\.class: unknown ISO 8608 class"),
    ({"length": -1}, r"ground_class\.length: must be > 0"),
    ({"fresh": 16, "chance": 0.99}, r"ground_class\.chance: 16 fresh profiles.*at most 0\.829.*"
                                    r"needs at least 299"),
    ({"colour": 1}, r"ground_class\.colour: unknown key; allowed: base, chance"),
    ({"fresh": 0}, r"ground_class\.fresh: must be an integer in \[1, 256\]"),
    ({"rms": 0.01}, r"give either class .* or rms with correlation_length"),
    ({"chance": 1}, r"ground_class\.chance: must be < 1: no finite number"),
    ({"class": None, "rms": 0.0, "correlation_length": 0.2},
     r"ground_class\.rms: must be > 0: ground of rms 0 is flat"),
]


@pytest.mark.parametrize("extra,msg", GROUND_ERRORS)
def test_bad_ground_classes_are_one_line_errors(extra, msg):
    with pytest.raises(ConfigError, match=msg):
        _gc(**extra)


def _study(tmp_path, body: str) -> str:
    base = (ROOT / "studies" / "cedra_energy.yaml").read_text()
    design = base[base.index("design:"):base.index("constraints:")]
    p = tmp_path / "ens.yaml"
    p.write_text(f"name: ens\nrover: {ROOT / 'configs' / 'cedra.yaml'}\nobjective: energy\n"
                 + body + design
                 + "constraints:\n  friction: {mu: 0.6}\n  clearance: {min: 0.02}\n"
                 "  transmission: {min_deg: 20}\n  spring_stroke: {min: 0.05, max: 0.30}\n"
                 "  envelope: {length: 1.10, height: 0.60}\n"
                 "nodes: 12\nverify_factor: 10\n"
                 "solver: {tol: 1.0e-5, max_iter: 300, backoff: 0.1}\n")
    return str(p)


STUDY_ERRORS = [
    ("terrain: x.yaml\nground_class: {class: B, length: 1, seeds: 2}\n",
     r"ground_class: give terrain \(one\), terrains \(a course\) or ground_class"),
    ("ground_class: {class: B, length: 1, seeds: 2}\naggregate: {cvar: 0}\n",
     r"aggregate\.cvar: must be > 0"),
    ("ground_class: {class: B, length: 1, seeds: 2}\naggregate: {cvar: 1.5}\n",
     r"aggregate\.cvar: must be > 0 and <= 1, got 1\.5"),
    ("ground_class: {class: B, length: 1, seeds: 2}\naggregate: max\n",
     r"aggregate: 'max' is not one of"),
    ("ground_class: {class: B, length: 1, seeds: 2, from: 5.0, base: "
     f"{ROOT / 'configs' / 'flat.yaml'}}}\n", r"ground_class\.from: the rough stretch \[5, 6\] m "
     r"is off the route"),
    (f"terrains:\n  - {{file: {ROOT / 'configs' / 'bump.yaml'}}}\n"
     f"  - {{file: {ROOT / 'configs' / 'sand_bump.yaml'}}}\naggregate: mean\n",
     r"aggregate: mean over terrains of soft and rigid ground"),
]


@pytest.mark.parametrize("body,msg", STUDY_ERRORS)
def test_bad_ground_class_studies_are_one_line_errors(tmp_path, body, msg):
    from rover_opt.design.study import load_study

    with pytest.raises(ConfigError, match=msg):
        load_study(_study(tmp_path, body))


def test_a_cvar_study_over_ground_profiles_is_verified_on_fresh_seeds(tmp_path):
    """Four ISO B profiles, CVaR at α = 0.5 (the worse two): the epigraph's objective is the
    sorted-sample CVaR of the scenario objectives at the optimum, neither their worst nor
    their mean; four fresh seeds, none a training seed, every metric's statistics in
    summary.json; the figure drawn."""
    from rover_opt.design.study import run_study

    p = _study(tmp_path, "ground_class: {class: B, length: 1.0, seeds: 4, fresh: 4, "
                         "chance: 0.4}\naggregate: {cvar: 0.5}\n")
    res = run_study(p, out=tmp_path / "run", progress=False)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert res.status == "optimal", s["verification_violations"]
    losses = list(s["scenario_objectives"].values())
    assert s["objective"] == pytest.approx(sorted_cvar(losses, 0.5), rel=1e-6)
    assert max(losses) > s["objective"] > np.mean(losses)  # neither the worst nor the mean
    assert s["aggregate"] == "cvar 0.5" and s["training_seeds"] == [1, 2, 3, 4]
    oos = s["out_of_sample"]
    assert oos["seeds"] == [5, 6, 7, 8] and not set(oos["seeds"]) & set(s["training_seeds"])
    e = oos["metrics"]["energy_J"]
    per = [v["metrics"]["energy_J"] for v in oos["per_seed"].values()]
    assert e["n"] == 4 and e["mean"] == pytest.approx(np.mean(per))
    assert e["ci95"][0] < e["mean"] < e["ci95"][1]
    assert oos["feasible"] == 4 and oos["certified"] is True
    assert oos["chance_lower_bound"] == pytest.approx(0.05 ** 0.25)
    # The top-level metrics of a ground class: the mean over its training profiles.
    tr = [v["optimized"]["energy_J"] for v in s["per_terrain"].values()]
    assert s["optimized"]["energy_J"] == pytest.approx(np.mean(tr))
    assert (tmp_path / "run" / "ensemble.png").stat().st_size > 0


def test_a_mean_study_is_the_sample_mean_and_uncertified_ground_is_not_optimal(tmp_path,
                                                                            monkeypatch):
    """The mean's objective is the scenarios' mean; where the fresh profiles do not show the
    chance (here: the re-runs told to fail one of four) the status is optimal_in_sample."""
    from rover_opt.design.study import out_of_sample as oos_mod
    from rover_opt.design.study import pipeline, run_study

    real = oos_mod.out_of_sample

    def one_fails(gc, rerun, progress=False):
        calls = []

        def failing(terrain):
            calls.append(1)
            m = rerun(terrain)
            if len(calls) == 1:
                m.feasible = False
            return m

        return real(gc, failing, progress)

    monkeypatch.setattr(pipeline, "out_of_sample", one_fails)
    p = _study(tmp_path, "ground_class: {class: B, length: 1.0, seeds: 2, fresh: 4, "
                         "chance: 0.4}\naggregate: mean\n")
    res = run_study(p, out=tmp_path / "run", progress=False)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["objective"] == pytest.approx(np.mean(list(s["scenario_objectives"].values())),
                                           rel=1e-9)
    assert res.status == "optimal_in_sample" and not res.success
    assert s["out_of_sample"]["feasible"] == 3 and s["out_of_sample"]["certified"] is False
    assert any("fresh ground: 3 of 4 profiles" in v for v in s["verification_violations"])
