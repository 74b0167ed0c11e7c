"""A ground-class design on its training profiles against fresh ones (docs/model.md §20)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: The metrics drawn, with their labels (lower is better but for the margin).
ENSEMBLE_METRICS = {"energy_J": "energy [J] (lower: better)",
                    "peak_torque_Nm": "peak torque [N·m] (lower: better)",
                    "mu_required_optimal": "μ_req, controller (lower: better)",
                    "min_normal_margin_N": "least N margin [N] (higher: better)"}


def ensemble_figure(per_terrain: dict, in_sample: dict, out_of_sample: dict, path: Path,
                    title: str) -> None:
    """Each metric of the optimized design on every training profile and every fresh one,
    with each group's mean and 95 % t interval of the mean (``in_sample`` and
    ``out_of_sample["metrics"]``: their statistics)."""
    fig, axes = plt.subplots(1, len(ENSEMBLE_METRICS), figsize=(13, 4.2))
    fresh = out_of_sample["per_seed"]
    for ax, (k, lab) in zip(axes, ENSEMBLE_METRICS.items(), strict=True):
        groups = [([v["optimized"].get(k, math.nan) for v in per_terrain.values()],
                   in_sample.get(k), "C0"),
                  ([v["metrics"].get(k, math.nan) for v in fresh.values()],
                   out_of_sample["metrics"].get(k), "C3")]
        for i, (vals, stats, color) in enumerate(groups):
            v = np.array([x for x in vals if isinstance(x, (int, float)) and math.isfinite(x)])
            if not len(v):
                continue
            jitter = np.linspace(-0.12, 0.12, len(v)) if len(v) > 1 else np.zeros(1)
            ax.plot(i + jitter, v, "o", color=color, alpha=0.6, ms=4)
            if stats and math.isfinite(stats["mean"]):
                lo, hi = stats["ci95"]
                m = stats["mean"]
                err = [[m - lo], [hi - m]] if math.isfinite(lo) else None
                ax.errorbar([i + 0.3], [m], yerr=err, fmt="s", color="k", ms=5, capsize=4)
        ax.set_xticks([0, 1], [f"training\n({len(per_terrain)})", f"fresh\n({len(fresh)})"])
        ax.set_xlim(-0.5, 1.6)
        ax.set_title(lab, fontsize=9)
        ax.grid(alpha=0.3)
    ok, n = out_of_sample["feasible"], out_of_sample["profiles"]
    fig.suptitle(f"{title}: {ok} of {n} fresh profiles keep every constraint (95 % lower bound "
                 f"{out_of_sample['chance_lower_bound']:.3f}, chance {out_of_sample['chance']:g});"
                 " squares: means with 95 % intervals", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["ENSEMBLE_METRICS", "ensemble_figure"]
