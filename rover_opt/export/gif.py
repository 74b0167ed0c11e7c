"""The GIF machinery of the animations (:mod:`.animate`): frames drawn by matplotlib on a
background drawn once (blitting), quantized as they are drawn, and written atomically."""

from __future__ import annotations

import io
import os
from pathlib import Path

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from rover_opt.core.runs import atomic_write  # noqa: E402
from rover_opt.rover.description import RoverDescription  # noqa: E402

MAX_FRAMES = 400
GIF_DPI = 80
GIF_WIDTH_PX = 1280  # wide enough to read a link's label and a wheel's contact
GIF_COLOURS = 64

def _save_gif(frames: list, path: Path, dt: float) -> None:
    """Write palette images as a looping GIF, ``dt`` seconds per frame (atomically)."""
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=max(20, int(round(1000 * dt))), loop=0)
    atomic_write(path, buf.getvalue())


def _thin(times: np.ndarray, fps: float) -> np.ndarray:
    """Indices of recorded frames about 1/fps apart (at most MAX_FRAMES)."""
    if len(times) < 2:
        return np.arange(len(times))
    every = max(1, int(round(1 / (fps * float(np.median(np.diff(times)))))))
    keep = np.arange(0, len(times), every)
    if len(keep) > MAX_FRAMES:
        keep = np.linspace(0, len(times) - 1, MAX_FRAMES).round().astype(int)
    return keep


def _links(rover: RoverDescription, names: list[str]) -> list[list[int]]:
    """The description's drawn polylines as indices into ``names`` (points not there left
    out)."""
    idx = {n: i for i, n in enumerate(names)}
    return [[idx[p] for p in ln if p in idx] for ln in rover.links]


def _zigzag(a: np.ndarray, b: np.ndarray, width: float) -> np.ndarray:
    """A spring drawn from ``a`` to ``b`` (m): straight ends, six zigzags between."""
    s = np.linspace(0, 1, 41)
    d = b - a
    nrm = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-9)
    zig = width * np.sign(np.sin(2 * np.pi * 6 * s)) * ((s > 0.15) & (s < 0.85))
    return a[None, :] + s[:, None] * d[None, :] + zig[:, None] * nrm[None, :]


def _springs(rover: RoverDescription, names: list[str]) -> list[tuple[int, int]]:
    """The springs' end points as indices into ``names`` (springs with an end not there left
    out)."""
    idx = {n: i for i, n in enumerate(names)}
    return [(idx[sp.a], idx[sp.b]) for sp in rover.springs if sp.a in idx and sp.b in idx]


def _draw_frames(path: Path, ground: tuple[np.ndarray, np.ndarray],
                 panels: list[tuple[str, list[dict]]], times: np.ndarray, title: str,
                 fps: float) -> int:
    """Write a GIF :data:`GIF_WIDTH_PX` wide: one panel per ``(title, layers)``, stacked on a
    shared x axis (the same instant in every panel); each layer has 'pos' (frames × points
    × 2), 'links', 'wheels' (indices of wheel centres), 'radius', 'color', 'label' and
    optionally 'springs' (index pairs) and 'lw'."""
    gx, gy = ground
    layers = [ly for _, lys in panels for ly in lys]
    allp = np.concatenate([ly["pos"].reshape(-1, 2) for ly in layers])
    r = max(ly["radius"] for ly in layers)
    x0, x1 = allp[:, 0].min() - r - 0.05, allp[:, 0].max() + r + 0.05
    y0 = min(gy.min(), allp[:, 1].min() - r) - 0.03
    y1 = allp[:, 1].max() + r + 0.05
    w_in = GIF_WIDTH_PX / GIF_DPI
    h_panel = min(6.0, 0.9 + (w_in - 1.2) * (y1 - y0) / (x1 - x0))
    fig, axes = plt.subplots(len(panels), 1, figsize=(w_in, 0.4 + h_panel * len(panels)),
                             sharex=True, squeeze=False)
    artists = []
    for ax, (ptitle, lys) in zip(axes[:, 0], panels, strict=True):
        ax.fill_between(gx, gy, gy.min() - 0.05, color="0.85")
        ax.plot(gx, gy, "k-", lw=1)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_ylabel("height [m]")
        for ly in lys:
            lines = [ax.plot([], [], "-", color=ly["color"], lw=ly.get("lw", 2), alpha=0.9,
                             label=ly["label"] if k == 0 else None)[0]
                     for k, _ in enumerate(ly["links"])]
            circles = [plt.Circle((0, 0), ly["radius"], fill=False, color=ly["color"], lw=1.2)
                       for _ in ly["wheels"]]
            for c in circles:
                ax.add_patch(c)
            springs = [ax.plot([], [], "-", color=ly.get("spring_color", "C3"), lw=1.2)[0]
                       for _ in ly.get("springs", ())]
            artists.append((ly, lines, circles, springs))
        ax.legend(loc="upper right", fontsize=10)
        if ptitle:
            ax.set_title(ptitle, fontsize=10)
    axes[-1, 0].set_xlabel("x [m]")
    stamp = axes[0, 0].text(0.01, 0.95, "", transform=axes[0, 0].transAxes, va="top",
                            fontsize=10)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()

    moving = [a for _, lines, circles, springs in artists for a in (*lines, *circles, *springs)]
    for a in (*moving, stamp):
        a.set_animated(True)  # left out of the background, drawn on it frame by frame
    try:
        # Each frame is quantized as it is drawn, so the final write only encodes (and Ctrl-C
        # is answered between frames instead of after a long quantization of all of them).
        fig.set_dpi(GIF_DPI)
        canvas = fig.canvas
        canvas.draw()  # the ground, axes and legends once (blitting: ~5× fewer draws)
        background = canvas.copy_from_bbox(fig.bbox)
        frames = []
        for k in range(len(times)):
            for ly, lines, circles, springs in artists:
                P = ly["pos"][k]
                for ln, idx in zip(lines, ly["links"], strict=True):
                    ln.set_data(P[idx, 0], P[idx, 1])
                for c, i in zip(circles, ly["wheels"], strict=True):
                    c.center = (P[i, 0], P[i, 1])
                for sp, (a, b) in zip(springs, ly.get("springs", ()), strict=True):
                    xy = _zigzag(P[a], P[b], 0.15 * ly["radius"])
                    sp.set_data(xy[:, 0], xy[:, 1])
            stamp.set_text(f"t = {times[k]:.2f} s")
            canvas.restore_region(background)
            for a in (*moving, stamp):
                a.axes.draw_artist(a)
            rgb = Image.frombuffer("RGBA", canvas.get_width_height(),
                                   canvas.buffer_rgba()).convert("RGB")
            frames.append(rgb.quantize(colors=GIF_COLOURS, method=Image.Quantize.MEDIANCUT))
        _save_gif(frames, path, 1 / max(fps, 1e-3))
    finally:
        plt.close(fig)
    return len(times)


__all__ = ["GIF_COLOURS", "GIF_DPI", "GIF_WIDTH_PX", "MAX_FRAMES"]
