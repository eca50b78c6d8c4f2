"""PNG figures laid out like the paper's (coordinates in rad or m, as everywhere in underact; estimates, ξ, input,
V)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from underact.verify.closedloop.simulate import Trajectory


@dataclass(frozen=True)
class ClaimBand:
    """A claim on a coordinate as a plot shows it: target ± band [rad or m], its text and verdict."""

    target: float
    band: float
    text: str
    passed: bool


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def _angle_plot(
    tr: Trajectory,
    i: int,
    q: str,
    target: float,
    wrapped: bool,
    bands: Sequence[ClaimBand],
    title: str,
    out: Path,
    unit: str = "rad",
) -> Path:
    """Coordinate ``i`` (named ``q``) against time in its ``unit`` (rad, or m for a prismatic joint), with its set
    point and its claims' bands; ``wrapped``: an angle, drawn within ±π of its set point."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    y = tr.x[:, i]
    if wrapped:
        d = y - target
        turns = int(np.round((d[-1] - np.arctan2(np.sin(d[-1]), np.cos(d[-1]))) / (2 * np.pi)))
        y = target + np.arctan2(np.sin(d), np.cos(d))
        y[1:][np.abs(np.diff(y)) > np.pi] = np.nan  # no line across a wrap
    ax.plot(tr.t, y, label=f"{q} (wrapped; {turns:+d} turns at the end)" if wrapped else q)
    ax.axhline(target, ls="--", c="k", lw=0.8, label="set point")
    for b in bands:
        color = "tab:green" if b.passed else "tab:red"
        lo, hi = b.target - b.band, b.target + b.band
        ax.axhspan(lo, hi, color=color, alpha=0.15, label=f"{'PASS' if b.passed else 'FAIL'}: {b.text}"[:70])
    ax.set_xlabel("Time (s)")
    ax.set_ylabel(f"{q} [{unit}]")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=7)
    return _save(fig, out / f"angle_{q}.png")


def write_plots(
    tr: Trajectory,
    out: Path,
    coordinates: Sequence[str],
    set_point: Sequence[float],
    estimates: Sequence[str],
    V: np.ndarray | None,
    title: str,
    figure_labels: dict[str, str] | None = None,
    angles: Sequence[bool] | None = None,
    bands: dict[str, list[ClaimBand]] | None = None,
) -> list[Path]:
    """One PNG per quantity; returns the paths written.

    angles: per coordinate, whether it is an angle: plotted wrapped to within ±π of its set point (the
    revolutions it made are counted in the label). bands: per coordinate, the claims on it, drawn as their band
    around the target with the verdict in the legend.
    """
    labels = figure_labels or {}
    paths = []
    for i, q in enumerate(coordinates):
        wrapped = angles is not None and angles[i]
        title_i = f"{title}: {q} {labels.get(q, '')}".strip()
        unit = "m" if angles is not None and not angles[i] else "rad"
        paths.append(_angle_plot(tr, i, q, set_point[i], wrapped, (bands or {}).get(q, []), title_i, out, unit))
    if estimates:
        fig, ax = plt.subplots(figsize=(6, 3.2))
        for k, name in enumerate(estimates):
            ax.plot(tr.t, tr.c[:, k], label=name)
        ax.set_xlabel("Time (s)")
        ax.set_ylabel("estimate")
        ax.set_yscale("symlog", linthresh=1e-4)
        ax.set_title(f"{title}: adaptive estimates {labels.get('estimates', '')}".strip())
        ax.legend(loc="best", fontsize=7)
        paths.append(_save(fig, out / "estimates.png"))
    if "xi" in tr.outputs:
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.plot(tr.t, tr.outputs["xi"])
        ax.set_xlabel("Time (s)")
        ax.set_ylabel("ξ")
        ax.set_title(f"{title}: ξ(t) {labels.get('xi', '')}".strip())
        paths.append(_save(fig, out / "xi.png"))
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(tr.t, tr.u[:, 0] if tr.u.ndim == 2 else tr.u)
    if tr.mode.any() and not tr.mode.all():
        ax.fill_between(
            tr.t,
            0,
            1,
            where=tr.mode == 0,
            transform=ax.get_xaxis_transform(),
            alpha=0.12,
            color="orange",
            label="swing-up",
        )
        ax.legend(loc="best")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("u (N·m)")
    ax.set_title(f"{title}: control input {labels.get('input', '')}".strip())
    paths.append(_save(fig, out / "input.png"))
    if V is not None:
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.plot(tr.t, V)
        ax.set_xlabel("Time (s)")
        ax.set_ylabel("V (2.17)")
        ax.set_yscale("log")
        ax.set_title(f"{title}: Lyapunov candidate (2.17)")
        paths.append(_save(fig, out / "lyapunov.png"))
    return paths
