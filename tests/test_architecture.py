"""The package's layout (docs/model.md, "Architecture"): every module imports on its own in a
fresh interpreter, modules stay small enough to read, and summary.json's one definition covers
every field. The layers themselves are import-linter's contract (`lint-imports` in CI)."""

import json
import pkgutil
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import rover_opt
from rover_opt.design.study import StudySummary

PACKAGE = Path(rover_opt.__file__).parent
MAX_LINES = 500


def modules() -> list[str]:
    return sorted(m.name for m in pkgutil.walk_packages(rover_opt.__path__, "rover_opt.")
                  if not m.name.endswith("__main__"))


# Run in a fresh interpreter: each module is imported first, after every rover_opt module is
# dropped from sys.modules (the third-party ones, CasADi, NumPy, stay: they close no cycle of
# ours, and loading them once keeps this to seconds instead of an interpreter per module).
FIRST_IMPORTS = """
import importlib, json, sys
failed = {}
for name in sys.argv[1:]:
    for m in [m for m in sys.modules if m == "rover_opt" or m.startswith("rover_opt.")]:
        del sys.modules[m]
    try:
        importlib.import_module(name)
    except Exception as e:
        failed[name] = f"{type(e).__name__}: {e}"
print(json.dumps(failed))
"""


def test_every_module_imports_first_in_a_fresh_interpreter():
    # A module imported first meets any cycle its imports close (the root package loads some
    # layers eagerly, so this also runs every module's imports in another order).
    names = modules()
    assert len(names) > 60 and "rover_opt.design.study.pipeline" in names
    p = subprocess.run([sys.executable, "-c", FIRST_IMPORTS, *names], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(p.stdout) == {}


def test_no_module_is_over_500_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long


def test_summary_json_order_names_every_field_once():
    names = [f.name for f in fields(StudySummary)]
    assert sorted(StudySummary.ORDER) == sorted(names)
    assert len(set(StudySummary.ORDER)) == len(StudySummary.ORDER)


def test_the_root_exports_resolve_and_the_cli_starts_light():
    # The design layer loads on first use: the CLI's start (--help, a one-line error) stays at
    # CasADi's cost, without pandas or matplotlib.
    code = ("import sys, rover_opt.cli; "
            "print(*(m in sys.modules for m in ('pandas', 'matplotlib', 'mujoco')))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.stdout.split() == ["False", "False", "False"], p.stderr
    for name in rover_opt.__all__:
        assert getattr(rover_opt, name) is not None, name
    assert set(rover_opt.__all__) <= set(dir(rover_opt))
