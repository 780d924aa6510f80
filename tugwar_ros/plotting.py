"""Plots with matplotlib's Agg backend (no display needed): profiles and Monte Carlo ensembles."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

FREQUENCY_LABEL = r"$f = \omega_h / \Omega$"
VELOCITY_LABEL = r"$\langle \hat U \rangle$"


def style_axes(axes, title: str = "", *, ylabel: str = VELOCITY_LABEL):
    """A velocity-frequency panel: zero line, axis labels, optional title."""
    axes.axhline(0.0, color="0.6", linewidth=0.8)
    axes.set_xlabel(FREQUENCY_LABEL)
    axes.set_ylabel(ylabel)
    if title:
        axes.set_title(title)
    return axes


def new_axes(title: str = "", width: float = 6.4, height: float = 4.4):
    figure, axes = plt.subplots(figsize=(width, height), constrained_layout=True)
    style_axes(axes, title)
    return figure, axes


def new_grid(rows: int, columns: int, *, width: float, height: float, title: str = "", **subplots):
    """A figure of rows x columns velocity-frequency panels; returns (figure, 2-D array of axes)."""
    figure, axes = plt.subplots(rows, columns, figsize=(width, height), constrained_layout=True,
                                squeeze=False, **subplots)
    for panel in axes.flat:
        style_axes(panel)
    if title:
        figure.suptitle(title)
    return figure, axes


MAX_LEGEND_ENTRIES = 24  # beyond this a legend hides the plot (and matplotlib's "best" place costs seconds)


def legend(axes, entries: int, what: str = "motors", **options) -> None:
    """A legend of ``entries`` labelled lines, or where there are too many, a note of how many."""
    if entries <= MAX_LEGEND_ENTRIES:
        axes.legend(**options)
    else:
        axes.text(0.01, 0.99, f"{entries} {what}: too many to label", transform=axes.transAxes, va="top",
                  fontsize="small")


def save(figure, path: Path | str) -> Path:
    """Write the figure (type from the suffix); a path that cannot be written is one line."""
    from tugwar_ros.errors import TugwarInputError

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(path, dpi=120)
    except (OSError, ValueError) as error:  # unwritable, a directory, disk full, unknown image type
        raise TugwarInputError(f"cannot write the plot {path}: {getattr(error, 'strerror', None) or error}"
                               .splitlines()[0]) from None
    finally:
        plt.close(figure)
    return path


def plot_profiles(path, frequencies, curves: Mapping[str, np.ndarray], *, title: str = "",
                  analytic: Mapping[str, np.ndarray] | None = None,
                  points: Mapping[str, tuple[Sequence[float], Sequence[float]]] | None = None) -> Path:
    """Velocity against frequency: solid ``curves``, dashed ``analytic`` ones, starred ``points``."""
    figure, axes = new_axes(title)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (name, velocity) in enumerate(curves.items()):
        color = colors[k % len(colors)]
        axes.plot(frequencies, velocity, color=color, linewidth=1.6, label=name)
        if analytic and name in analytic:
            axes.plot(frequencies, analytic[name], color=color, linestyle="--", linewidth=1.2)
        if points and name in points:
            axes.plot(*points[name], linestyle="none", marker="*", markersize=11, color="tab:red")
    if analytic:
        axes.plot([], [], color="0.3", linestyle="--", label="decoupled, Eq (31)")
    axes.legend(fontsize="small")
    return save(figure, path)


MAX_DRAWN_REALIZATIONS = 1000  # curves drawn one by one; a larger ensemble is drawn as its envelope too


def plot_ensemble(path, frequencies, velocities: np.ndarray, nominal: np.ndarray, *, title: str = "") -> Path:
    """Every realization (thin grey; at most MAX_DRAWN_REALIZATIONS of them, the rest within the
    shaded envelope of all), their mean and the design (Fig. 8 style)."""
    from matplotlib.collections import LineCollection

    figure, axes = new_axes(title)
    count = velocities.shape[0]
    drawn = velocities[:MAX_DRAWN_REALIZATIONS]
    curves = np.stack([np.broadcast_to(frequencies, drawn.shape), drawn], axis=-1)  # (K, F, 2)
    axes.add_collection(LineCollection(curves, colors="0.55", linewidths=0.4, alpha=0.5,
                                       label=f"{len(drawn)} of {count} realizations" if count > len(drawn)
                                       else f"{count} realizations"))
    if count > len(drawn):
        axes.fill_between(frequencies, velocities.min(axis=0), velocities.max(axis=0), color="0.85", zorder=0,
                          label="envelope of all")
    axes.autoscale_view()
    axes.plot(frequencies, velocities.mean(axis=0), color="tab:blue", linewidth=1.8, label="ensemble mean")
    axes.plot(frequencies, nominal, color="tab:red", linestyle="--", linewidth=1.4, label="design")
    axes.legend(fontsize="small")
    return save(figure, path)
