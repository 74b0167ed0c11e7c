"""Compiled kernels (rover_opt.core.compiled) against CasADi's virtual machine, and the batched
traction QPs against the per-state ones."""

import logging

import numpy as np
import pandas as pd
import pytest

from rover_opt import RoverModel, load_rover, load_terrain
from rover_opt.analysis.simulate import _route_ok, build_route, inverse_dynamics
from rover_opt.core import compiled as comp
from rover_opt.core.compiled import compile_function, use_kernels
from rover_opt.rover.dynamics import TERM_NAMES
from rover_opt.rover.traction import TractionController
from tests.common import BUMP, ROOT, default_sigint

HAVE_CC = comp.compiler() is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
REL = 1e-12      # compiled vs VM, relative to each output's largest entry on the route
QP_TOL = 1e-9    # batched vs per-state QP: N·m for torques, N for forces and violations


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| over max |b| (0 when both vanish)."""
    a, b = np.asarray(a), np.asarray(b)
    scale = np.abs(b).max()
    d = np.abs(a - b).max()
    return 0.0 if d == 0 else float(d / scale)


@pytest.fixture(scope="module")
def rocker_model():
    return RoverModel(load_rover(ROOT / "configs" / "rocker_bogie.yaml"), load_terrain(BUMP))


@pytest.fixture
def fresh_warning(monkeypatch):
    """A process that has not warned yet, with the loaded-library memo cleared."""
    monkeypatch.setattr(comp, "_warned", False)
    monkeypatch.setattr(comp, "_loaded", {})


@needs_cc
@pytest.mark.parametrize("which", ["cedra", "rocker"])
def test_compiled_terms_agree_with_the_vm_along_the_route(request, which, bump_route):
    model = request.getfixturevalue("bump_model" if which == "cedra" else "rocker_model")
    route = bump_route if which == "cedra" else build_route(model, step=5e-3)
    C, th = route.C, model.theta0
    assert model.compile_kernels()  # not left to the background
    ker = model.kernel("terms")
    assert ker.is_a("External")  # really compiled, not the fallback
    n = len(C)
    out_c = ker.map(n)(C.T, th)
    out_vm = model.terms.map(n)(C.T, th)    # the same SX function in the VM
    out_lu = model.terms_lu.map(n)(C.T, th)  # the original LAPACK LU formulation
    for k, a, b, c in zip(TERM_NAMES, out_c, out_vm, out_lu, strict=True):
        assert rel_err(a, b) <= REL, k
        assert rel_err(a, c) <= REL, k
    # RouteTerms through the public path, with and without kernels.
    T = model.evaluate_route(C, th)
    with use_kernels(False):
        T0 = model.evaluate_route(C, th)
    for k in TERM_NAMES:
        assert rel_err(getattr(T, k), getattr(T0, k)) <= REL, k


@needs_cc
def test_compiled_march_matches_the_python_newton(bump_model):
    th = bump_model.theta0
    lo, hi = bump_model.kin.route(th)
    xs = np.linspace(lo, hi, 400)
    assert bump_model.compile_kernels()
    assert bump_model.kin.advance_kernel().is_a("External")
    C = bump_model.kin.march(xs, th)
    with use_kernels(False):
        C0 = bump_model.kin.march(xs, th)
    assert np.abs(C - C0).max() < 1e-11  # both closed to 1e-12 m
    phi = np.asarray(bump_model.kin.closure.map(len(C))(C.T, th)[0])
    assert np.abs(phi).max() < 1e-12


@needs_cc
def test_second_compile_is_a_cache_hit(tmp_path, monkeypatch, fresh_warning, bump_model):
    monkeypatch.setenv("ROVER_OPT_CACHE", str(tmp_path))
    f = bump_model.rates
    n0 = dict(comp.STATS)
    g = compile_function(f, "rates_test")
    assert comp.STATS["compiled"] == n0["compiled"] + 1
    libs = list(tmp_path.glob("rates_test_*.so"))
    assert len(libs) == 1 and comp.digest(f) in libs[0].name
    mtime = libs[0].stat().st_mtime_ns
    monkeypatch.setattr(comp, "_loaded", {})  # as a new process would: load from the folder
    g2 = compile_function(f, "rates_test")
    assert comp.STATS["compiled"] == n0["compiled"] + 1
    assert comp.STATS["cached"] == n0["cached"] + 1
    assert libs[0].stat().st_mtime_ns == mtime
    assert list(tmp_path.glob("*.so")) == libs  # no second library, no temporary left over
    assert not [p for p in tmp_path.iterdir() if p.is_dir()]
    c = bump_model.kin.guess(-0.3)
    c = bump_model.kin.assemble(-0.3, bump_model.theta0, c)
    for a, b, v in zip(g(c, bump_model.theta0), g2(c, bump_model.theta0),
                       f(c, bump_model.theta0), strict=True):
        assert rel_err(a, v) <= REL and rel_err(b, v) <= REL


def test_a_different_rover_is_a_different_library(bump_model, rocker_model):
    assert comp.digest(bump_model.terms) != comp.digest(rocker_model.terms)
    # The terrain is part of the function: CEDRA on flat ground is another key.
    flat = RoverModel(bump_model.rover, load_terrain(ROOT / "configs" / "flat.yaml"))
    assert comp.digest(flat.terms) != comp.digest(bump_model.terms)


@pytest.mark.parametrize("how", ["disabled", "no compiler", "not generatable"])
def test_fallback_warns_once_and_gives_the_same_numbers(how, monkeypatch, caplog,
                                                        fresh_warning, bump_model, bump_route):
    if how == "disabled":
        monkeypatch.setenv("ROVER_OPT_COMPILE", "0")
    elif how == "no compiler":
        monkeypatch.setenv("ROVER_OPT_CC", "no-such-c-compiler-rover-opt")
        monkeypatch.setenv("PATH", "/nonexistent")
    C, th = bump_route.C, bump_model.theta0
    # The CLI's logging setup (other tests) may stop propagation to caplog's root handler.
    monkeypatch.setattr(logging.getLogger("rover_opt"), "propagate", True)
    with caplog.at_level(logging.WARNING, logger="rover_opt"):
        if how == "not generatable":  # LAPACK LU cannot be generated as C
            f = bump_model.terms_lu
            assert compile_function(f) is f
            assert compile_function(f) is f
        else:
            model = RoverModel(bump_model.rover, bump_model.terrain)
            assert model.kernel("terms") is model.terms  # the VM
            assert model.kin.advance_kernel() is not None
            T = model.evaluate_route(C, th)
            with use_kernels(False):  # the reference, without touching bump_model's kernels
                T_ref = bump_model.evaluate_route(C, th)
            for k in TERM_NAMES:
                assert rel_err(getattr(T, k), getattr(T_ref, k)) <= REL, k
            # the VM march kernel closes the linkage like the compiled one
            xs = bump_route.xs[:50]
            with use_kernels(False):
                C0 = bump_model.kin.march(xs, th)
            assert np.abs(model.kin.march(xs, th) - C0).max() < 1e-11
    # The call phase's records, each once: pytest 9.2 hands a record to its handler both on
    # the named logger and, propagated, on the root (the same object twice).
    seen = {id(r): r for r in caplog.get_records("call")
            if r.name == "rover_opt" and "virtual machine" in r.getMessage()}
    assert len(seen) == 1, [r.getMessage() for r in seen.values()]
    why = {"disabled": "ROVER_OPT_COMPILE=0", "no compiler": "no C compiler",
           "not generatable": "failed"}[how]  # the LU solve does not compile as C
    assert why in next(iter(seen.values())).getMessage()


def _same(batch, results):
    """Batched and per-state results agree: torques, forces, flags and violations."""
    assert len(batch) == len(results)
    for i, r in enumerate(results):
        b = batch.at(i)
        assert np.abs(b.tau - r.tau).max() <= QP_TOL
        assert np.abs(b.N - r.N).max() <= QP_TOL and np.abs(b.f - r.f).max() <= QP_TOL
        assert abs(b.power - r.power) <= QP_TOL * max(1.0, r.power)
        assert b.feasible == r.feasible
        assert [(v.wheel, v.kind) for v in b.violations] == [(v.wheel, v.kind)
                                                             for v in r.violations]
        for v, w in zip(b.violations, r.violations, strict=True):
            assert v.amount == w.amount or abs(v.amount - w.amount) <= QP_TOL


@pytest.mark.parametrize("objective", ["loss", "peak"])
@pytest.mark.parametrize("case", ["0.2 m/s", "0.5 m/s", "udot"])
def test_batched_qp_equals_per_state_qp(bump_model, bump_route, objective, case):
    T = bump_route.terms
    n = len(T)
    tc = TractionController(bump_model, objective=objective)
    u = {"0.2 m/s": 0.2, "0.5 m/s": 0.5, "udot": 0.2}[case]
    udot = 0.4 * np.sin(np.arange(n) / 20.0) if case == "udot" else np.zeros(n)
    batch = tc.solve_route(T, u, udot)
    per_state = [tc.solve(T.at(i), u, float(udot[i])) for i in range(n)]
    _same(batch, per_state)
    if case == "0.5 m/s":  # the reference cannot cross at 0.5 m/s: the flags are exercised
        assert (~batch.feasible).sum() > 10
    if case == "0.2 m/s":
        assert batch.feasible.all()
    if objective == "loss":
        eq = tc.equal_route(T, u, udot)
        _same(eq, [tc.equal(T.at(i), u, float(udot[i])) for i in range(n)])
    # in chunks, stopping at the first infeasible chunk
    part = tc.solve_route(T, u, udot, chunk=100, stop_at_infeasible=True)
    k = len(part)
    _same(part, per_state[:k])
    assert k == n or not part.feasible[-100:].all()


def test_batched_qp_is_the_per_state_loop_under_legacy(bump_model, bump_route):
    tc = TractionController(bump_model)
    T = bump_route.terms.slice(0, 40)
    with use_kernels(False):
        legacy = tc.solve_route(T, 0.5)
    _same(legacy, [tc.solve(T.at(i), 0.5) for i in range(len(T))])


@pytest.mark.parametrize("u", [0.2, 0.5])
def test_inverse_run_and_speed_check_equal_the_legacy_path(bump_model, bump_route, u):
    new = inverse_dynamics(bump_model, speed=u, route=bump_route)
    with use_kernels(False):
        old = inverse_dynamics(bump_model, speed=u, route=bump_route)
    assert list(new.data.columns) == list(old.data.columns)
    for col in new.data.columns:
        a, b = new.data[col], old.data[col]
        if pd.api.types.is_bool_dtype(a) or not pd.api.types.is_numeric_dtype(a):
            assert a.dtype == b.dtype and (a == b).all(), col
        else:
            np.testing.assert_allclose(a, b, rtol=0, atol=QP_TOL, err_msg=col)
    assert new.infeasible_qp == old.infeasible_qp
    assert new.infeasible_equal == old.infeasible_equal
    assert new.success == (u == 0.2)
    tc = TractionController(bump_model)
    for mode in ("qp", "equal"):
        got = _route_ok(tc, bump_route, u, mode)
        with use_kernels(False):
            assert got == _route_ok(tc, bump_route, u, mode)


@needs_cc
def test_compiled_nlp_callbacks_equal_the_vm_and_auto_uses_the_cache(tmp_path, monkeypatch,
                                                                      fresh_warning):
    """The NLP's Jacobian, ∇f and Hessian through the compiled per-node functions are the
    VM's to 1e-12, and so is the solve; 'auto' loads them once cached and otherwise (a single
    small solve, where compiling would not pay) stays in the VM without a warning."""
    from tests.design.test_transcription import _small

    monkeypatch.setenv("ROVER_OPT_CACHE", str(tmp_path))
    fallbacks = comp.STATS["fallback"]
    vm = _small()
    assert vm.compiled_callbacks is False and not list(tmp_path.glob("nlp_*.so"))
    cc = _small(compiled=True)
    assert cc.compiled_callbacks is True and len(list(tmp_path.glob("nlp_*.so"))) == 3
    x, p = vm.x0(), vm.weights_vector({"energy": 1.0, "peak_torque": 0.5})
    lam = np.random.default_rng(3).standard_normal(vm.rows.size)
    for name, args in (("jac_g", (x, p)), ("grad_f", (x, p)), ("hess_lag", (x, p, 0.7, lam))):
        out_c, out_v = cc.functions[name](*args), vm.functions[name](*args)
        out_c, out_v = (o if isinstance(o, tuple | list) else [o] for o in (out_c, out_v))
        for a, b in zip(out_c, out_v, strict=True):
            assert rel_err(np.asarray(a.nonzeros()), np.asarray(b.nonzeros())) <= REL, name
    ra, rb = (q.solve({"energy": 1.0}, max_iter=30) for q in (cc, vm))
    assert ra.status == rb.status and ra.stats["iterations"] == rb.stats["iterations"]
    assert rel_err(ra.x, rb.x) <= 1e-9
    assert ra.stats["compiled_callbacks"] and not rb.stats["compiled_callbacks"]
    assert _small().compiled_callbacks is True  # now cached: 'auto' takes them
    assert _small(compiled=False).compiled_callbacks is False
    assert comp.STATS["fallback"] == fallbacks


@needs_cc
@pytest.mark.parametrize("damage", ["truncated", "no checksum", "garbage, checksum matching"])
def test_a_damaged_cached_library_is_compiled_again(damage, tmp_path, monkeypatch,
                                                    fresh_warning, bump_model):
    """A library cut short would kill the process on loading (SIGBUS): its checksum file
    catches it, as it does a cache from before checksums; a whole file that does not load is
    compiled again once. The numbers stay those of the VM."""
    import hashlib
    import os

    monkeypatch.setenv("ROVER_OPT_CACHE", str(tmp_path))
    f = bump_model.rates
    compile_function(f, "rates_dmg")
    (lib,) = tmp_path.glob("rates_dmg_*.so")
    side = lib.with_name(lib.name + ".sha256")
    assert side.read_text() == hashlib.sha256(lib.read_bytes()).hexdigest()
    data = lib.read_bytes()
    # A new file, as another process would leave it: this process has the old one mapped,
    # and cutting that short in place would crash it, not test the loader.
    if damage == "truncated":
        lib.unlink()
        lib.write_bytes(data[:20000])
    elif damage == "no checksum":
        side.unlink()
    else:
        lib.unlink()
        lib.write_bytes(b"garbage")
        side.write_text(hashlib.sha256(b"garbage").hexdigest())
    # A new process loads it (one that had it loaded would be handed its old copy).
    import json
    import subprocess
    import sys

    code = f"""
import json, numpy as np
from rover_opt import RoverModel, load_rover, load_terrain
from rover_opt.core import compiled as comp
m = RoverModel(load_rover({str(ROOT / "configs" / "cedra.yaml")!r}), load_terrain({str(BUMP)!r}))
g = comp.compile_function(m.rates, "rates_dmg")
c = m.kin.assemble(-0.3, m.theta0, m.kin.guess(-0.3))
err = max(float(np.abs(np.asarray(a) - np.asarray(v)).max() / np.abs(np.asarray(v)).max())
          for a, v in zip(g(c, m.theta0), m.rates(c, m.theta0)))
print(json.dumps({{"stats": comp.STATS, "err": err, "vm": g is m.rates}}))
"""
    env = {**os.environ, "ROVER_OPT_CACHE": str(tmp_path)}
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr[-800:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    # terms/advance are not in this cache folder's way: only rates_dmg is compiled again
    assert not out["vm"] and out["stats"]["fallback"] == 0 and out["stats"]["compiled"] >= 1
    assert out["err"] <= REL
    assert side.read_text() == hashlib.sha256(lib.read_bytes()).hexdigest()


@needs_cc
def test_stale_build_folders_are_removed_and_fresh_ones_kept(tmp_path, monkeypatch,
                                                             fresh_warning, bump_model):
    import os
    import time

    monkeypatch.setenv("ROVER_OPT_CACHE", str(tmp_path))
    old, new = tmp_path / "build-dead", tmp_path / "build-busy"
    for d in (old, new):
        d.mkdir()
        (d / "x.c").write_text("int x;")
    t = time.time() - 2 * comp.STALE_BUILD
    os.utime(old, (t, t))
    compile_function(bump_model.rates, "rates_stale")
    assert not old.exists() and new.exists()


_FAKE_CC = """#!/bin/sh
sleep 300 &
echo $! > "{pidfile}"
wait
"""


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM to a worker"])
def test_a_stopped_compile_kills_the_compiler_and_leaves_no_build_folder(how, tmp_path):
    """Ctrl-C (or a sweep worker's SIGTERM, SIGINT being ignored there) during a compile:
    the compiler's whole process group dies with it and its build folder is removed."""
    import os
    import signal
    import subprocess
    import sys
    import time

    pidfile = tmp_path / "grandchild.pid"
    cc = tmp_path / "fakecc.sh"
    cc.write_text(_FAKE_CC.format(pidfile=pidfile))
    cc.chmod(0o755)
    cache = tmp_path / "cache"
    ignore = "signal.signal(signal.SIGINT, signal.SIG_IGN); " if how != "SIGINT" else ""
    code = ("import signal, casadi as ca; " + ignore
            + "from rover_opt.core.compiled import compile_function; x = ca.SX.sym('x'); "
            + "compile_function(ca.Function('f', [x], [x * x]))")
    env = {**os.environ, "ROVER_OPT_CACHE": str(cache), "ROVER_OPT_CC": str(cc),
           "ROVER_OPT_COMPILE": "1"}
    p = subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.PIPE,
                         preexec_fn=default_sigint)
    t0 = time.monotonic()
    while not pidfile.exists() or not pidfile.read_text().strip():
        assert time.monotonic() - t0 < 30 and p.poll() is None
        time.sleep(0.05)
    grandchild = int(pidfile.read_text())
    p.send_signal(signal.SIGINT if how == "SIGINT" else signal.SIGTERM)
    p.communicate(timeout=10)
    assert p.returncode != 0
    def alive(pid: int) -> bool:  # a zombie (killed, not yet reaped by init) counts as dead
        try:
            status = open(f"/proc/{pid}/status").read()
        except FileNotFoundError:
            return False
        return "\nState:\tZ" not in status

    t0 = time.monotonic()
    while alive(grandchild) and time.monotonic() - t0 < 5:
        time.sleep(0.05)
    assert not alive(grandchild)
    assert not list(cache.glob("build-*")) and not list(cache.glob("*.so"))


def test_an_unknown_switch_value_is_taken_as_on_with_one_warning(monkeypatch):
    import logging

    records: list[logging.LogRecord] = []
    h = logging.Handler()
    h.emit = records.append
    lg = logging.getLogger("rover_opt")
    lg.addHandler(h)
    monkeypatch.setattr(comp, "_odd_env", set())
    try:
        monkeypatch.setenv("ROVER_OPT_COMPILE", "garbage")
        assert comp.enabled() and comp.enabled()
        for v, on in (("OFF", False), (" no ", False), ("Yes", True), ("", True)):
            monkeypatch.setenv("ROVER_OPT_COMPILE", v)
            assert comp.enabled() is on
    finally:
        lg.removeHandler(h)
    msgs = [r.getMessage() for r in records]
    assert msgs == ["ROVER_OPT_COMPILE='garbage' is not one of 1, true, yes, on, 0, false, no, "
                    "off: taken as on"]


@needs_cc
def test_new_ground_runs_in_the_vm_while_its_kernels_compile_in_the_background(
        tmp_path, monkeypatch, fresh_warning, cedra):
    """A bump of a height no other test uses (its kernels are in no cache): the first route
    runs in the VM at once, the kernels come in from the background with the same numbers,
    and the next process finds them cached."""
    from rover_opt.ground.features import Bump
    from rover_opt.ground.terrain import Terrain

    monkeypatch.setenv("ROVER_OPT_CACHE", str(tmp_path))
    monkeypatch.setenv("ROVER_OPT_BACKGROUND", "1")
    terrain = Terrain((Bump(0.0731, 0.4, 0.0),), name="odd bump")
    m = RoverModel(cedra, terrain)
    xs = np.linspace(*m.kin.route(m.theta0), 200)
    C = m.kin.march(xs, m.theta0)
    T = m.evaluate_route(C, m.theta0)
    assert not m.kernel("terms").is_a("External")  # served by the VM meanwhile
    assert comp.wait_for_background(300)
    assert m.kernel("terms").is_a("External") and m.kin.advance_kernel().is_a("External")
    C2 = m.kin.march(xs, m.theta0)
    T2 = m.evaluate_route(C2, m.theta0)
    assert np.abs(C2 - C).max() < 1e-12
    for k in TERM_NAMES:
        assert rel_err(getattr(T2, k), getattr(T, k)) <= REL, k
    assert len(list(tmp_path.glob("terms_*.so"))) == 1
    assert len(list(tmp_path.glob("advance_*.so"))) == 1
    monkeypatch.setattr(comp, "_loaded", {})  # a new process: loaded from the cache at once
    again = RoverModel(cedra, terrain)
    assert again.kernel("terms").is_a("External")


def test_one_off_ground_queues_no_compile(tmp_path, monkeypatch, fresh_warning, cedra):
    """Inside cache_only() (a climb's step heights), and with ROVER_OPT_BACKGROUND=0, a
    kernel that is not cached is the VM and nothing is compiled."""
    from rover_opt.ground.features import Bump
    from rover_opt.ground.terrain import Terrain

    monkeypatch.setenv("ROVER_OPT_CACHE", str(tmp_path))
    for how, height in (("cache_only", 0.0611), ("env", 0.0612)):
        monkeypatch.setenv("ROVER_OPT_BACKGROUND", "1" if how == "cache_only" else "0")
        m = RoverModel(cedra, Terrain((Bump(height, 0.4, 0.0),), name="one-off"))
        queued = len(comp._BACKGROUND.pending)
        if how == "cache_only":
            with comp.cache_only():
                ker = m.kernel("terms")
        else:
            ker = m.kernel("terms")
        assert ker is m.terms and len(comp._BACKGROUND.pending) == queued, how
    assert comp.wait_for_background(60)
    assert not list(tmp_path.glob("*.so"))
