"""What the tests share besides fixtures: the repository's paths, a second rover description
(a rigid two-wheel cart) and a helper that assembles a model at a position."""

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CEDRA = ROOT / "configs" / "cedra.yaml"
BUMP = ROOT / "configs" / "bump.yaml"


def cart_dict() -> dict:
    """A rigid two-wheel cart: the second description the machinery must handle."""
    return {
        "name": "cart",
        "parameters": {"L": 0.6, "a": 0.25, "h": 0.15, "r": 0.08, "m_body": 12.0,
                       "I_body": 0.4, "m_wheel": 1.0, "I_wheel": 0.01},
        "positive": ["L", "r", "m_body", "I_body", "m_wheel", "I_wheel"],
        "angles": {"psi": 0.0},
        "root": "rear", "reference_wheel": "front",
        "wheel": {"radius": "r", "mass": "m_wheel", "inertia": "I_wheel"},
        "wheels": [{"name": "rear", "centre": "R", "carrier": "psi", "x_guess": 0.0},
                   {"name": "front", "centre": "F", "carrier": "psi", "x_guess": 0.6}],
        "points": {"F": ["R", "psi", ["L", 0]], "C": ["R", "psi", ["a", "h"]]},
        "bodies": {"body": {"angle": "psi", "mass": "m_body", "inertia": "I_body", "com": "C"}},
        "motors": {"stall_torque": 6.0, "no_load_speed": 6.0, "loss_coefficient": 0.11},
        "ground": {"mu": 0.6},
        "drive": {"speed": 0.2, "top_speed": 0.5},
        "links": [["R", "F"], ["R", "C", "F"]],
    }


def default_sigint() -> None:
    """``preexec_fn`` of a child that a test sends Ctrl-C: SIGINT as at a terminal, even when
    the tests themselves run where it is ignored (a background job of a script)."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def assemble_at(model, x2, step=2e-3):
    lo, _ = model.kin.route(model.theta0)
    xs = np.linspace(lo, x2, max(2, int((x2 - lo) / step) + 1))
    return model.kin.march(xs, model.theta0)[-1]
