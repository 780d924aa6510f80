"""The paper's Figs. 3-8: what each figure shows, computed from the model and drawn (no ROS).

Every figure overlays the two models of Sec. II C: the *numerics*, the coupled model of Eq (18)
integrated in time and averaged (Eq 23), and the *analytic* decoupled model, Eq (31).  The coupled
model is called once per figure, batched over all of the figure's motors and frequencies.

=====  ============================================  ==================================================
Fig.   motors (``config/motors``)                    curves
=====  ============================================  ==================================================
3      fig3_p0 .. fig3_p4, (n1, n2) = (1-p/4, p/4)   coupled solid, decoupled dashed, one colour a motor
4      fig4_0 .. fig4_4, triple-helical family       likewise
5      fig5, the two-helix tug-of-war motor          coupled vs decoupled, transition points (Eqs 28, 32)
6      fig6, the reversing triple-helical motor      likewise, and the crossover f0 (Eq 37)
7      fig7a, b, c, d, i, j (reconstructed designs)  a panel each: decoupled (Eq 31), coupled, and the
                                                     prescribed transition points as red stars
8      fig8, fabrication-error Monte Carlo           every realization, their mean, the design
=====  ============================================  ==================================================

The paper prints no numbers for the Fig. 7 designs; the fig7* motors are reconstructions by the
inverse design (Eqs 39-43), so their prescription is their own transition points.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.io.paths import motor_directory
from tugwar_ros.model import (
    MonteCarloResult,
    Motor,
    TransitionPoints,
    crossover_frequency,
    decoupled_velocity,
    monte_carlo,
    motor_coefficients,
    transition_points,
    velocity_profile,
)

# kinds of figure, each drawn its own way
FAMILY, COMPARISON, DESIGNS, ENSEMBLE = "family", "comparison", "designs", "ensemble"


@dataclass(frozen=True)
class MonteCarloSetup:
    """Fig. 8's experiment: ``count`` realizations, 3 sigma = ``error`` x every design feature."""

    count: int
    error: float
    seed: int


@dataclass(frozen=True)
class FigureSpec:
    """What one figure is: its motors, its frequency grid and how accurately the coupled model runs."""

    number: int
    title: str
    kind: str
    motors: tuple[str, ...]
    maximum_frequency: float
    frequency_count: int
    tolerance: float  # coupled model: target absolute error of each average
    mark_crossover: bool = False  # Eq (37), for balanced (Eq 34) three-helix motors
    monte_carlo: MonteCarloSetup | None = None

    def frequencies(self) -> np.ndarray:
        """``frequency_count`` cell midpoints of (0, maximum_frequency].

        Midpoints, not the cell edges: the shipped motors have round critical frequencies (f = 9
        for the lone helix of fig3_p0), and exactly at a step-out frequency the slip period of
        the coupled model diverges, so its average would never converge there.
        """
        spacing = self.maximum_frequency / self.frequency_count
        return (np.arange(self.frequency_count) + 0.5) * spacing


FIGURES: dict[int, FigureSpec] = {
    spec.number: spec
    for spec in (
        FigureSpec(3, r"Fig. 3: two-helix transchiral motors, $(n_1, n_2) = (1 - p/4,\ p/4)$", FAMILY,
                   tuple(f"fig3_p{p}" for p in range(5)), 15.0, 200, 1e-3),
        FigureSpec(4, r"Fig. 4: triple-helical motors, $(h_1, h_2, h_3) = (+1, -1, +1)$", FAMILY,
                   tuple(f"fig4_{k}" for k in range(5)), 15.0, 200, 1e-3),
        FigureSpec(5, "Fig. 5: double-helical tug-of-war motor", COMPARISON, ("fig5",), 15.0, 300, 5e-4),
        FigureSpec(6, "Fig. 6: triple-helical motor with a reversing band", COMPARISON, ("fig6",),
                   12.0, 300, 5e-4, mark_crossover=True),
        FigureSpec(7, "Fig. 7: inverse designs (Eqs 39-43), reconstructed", DESIGNS,
                   tuple(f"fig7{panel}" for panel in "abcdij"), 15.0, 200, 1e-3, mark_crossover=True),
        FigureSpec(8, "Fig. 8: fabrication errors", ENSEMBLE, ("fig8",), 30.0, 200, 1e-3,
                   monte_carlo=MonteCarloSetup(count=100, error=0.05, seed=8)),
    )
}
FIGURE_NUMBERS = tuple(sorted(FIGURES))


def parse_selection(text: str) -> tuple[int, ...]:
    """``--only``: '5,6' -> (5, 6), in figure order, duplicates dropped; one-line error otherwise."""
    allowed = ", ".join(str(number) for number in FIGURE_NUMBERS)
    chosen = set()
    for item in text.split(","):
        item = item.strip()
        try:
            number = int(item)
        except ValueError:
            number = None
        if number not in FIGURES:
            raise TugwarInputError(f"--only {text!r}: {item!r} is not one of the figures; "
                                   f"allowed: comma-separated figure numbers from {allowed}")
        chosen.add(number)
    return tuple(sorted(chosen))


@dataclass(frozen=True)
class FigureData:
    """Everything one figure plots and tabulates; velocity arrays are (motors, frequencies)."""

    spec: FigureSpec
    motors: tuple[Motor, ...]
    frequencies: np.ndarray
    coupled: np.ndarray  # Eqs (18, 23), time-averaged; for Fig. 8 the design itself
    decoupled: np.ndarray  # Eq (31)
    error: np.ndarray  # coupled averages' error estimates; for Fig. 8 the realizations'
    points: tuple[TransitionPoints, ...]  # Eqs (28, 32), per motor
    crossovers: np.ndarray  # Eq (37) per motor, NaN where there is none
    ensemble: MonteCarloResult | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(motor.name for motor in self.motors)

    @property
    def unconverged(self) -> int:
        """Coupled averages that missed the tolerance (an unverified window has error = inf)."""
        return int((self.error > self.spec.tolerance).sum())

    def table(self) -> tuple[list[str], list[np.ndarray]]:
        """The CSV behind the figure: a header and one column per curve."""
        if self.ensemble is not None:
            result = self.ensemble
            return (["frequency", "design", "mean", "spread", "wrong_way_fraction"],
                    [self.frequencies, result.nominal, result.mean, result.spread, result.wrong_way])
        header, columns = ["frequency"], [self.frequencies]
        for row, name in enumerate(self.names):
            header += [f"{name}_coupled", f"{name}_decoupled"]
            columns += [self.coupled[row], self.decoupled[row]]
        return header, columns

    def point_table(self) -> tuple[list[str], list[list]] | None:
        """The marked points: transition points (Eqs 28, 32) and crossovers (Eq 37), or None."""
        if self.spec.kind not in (COMPARISON, DESIGNS):
            return None
        rows = []
        for name, points, crossover in zip(self.names, self.points, self.crossovers):
            rows += [[name, "transition", i + 1, f, u]
                     for i, (f, u) in enumerate(zip(points.frequencies.tolist(), points.velocities.tolist()))]
            if self.spec.mark_crossover and np.isfinite(crossover):
                rows.append([name, "crossover", 0, float(crossover), 0.0])
        return ["motor", "kind", "index", "frequency", "velocity"], rows


def compute_figure(number: int, directory: Path | str | None = None, profile=velocity_profile) -> FigureData:
    """Run the models for figure ``number``, reading its motors from ``directory`` (the shipped ones).

    ``profile`` solves the coupled model: :func:`velocity_profile` or a look-alike such as
    :class:`tugwar_ros.sweeps.ChunkedProfile`, which runs the figure's cases in chunks on a cluster.
    """
    spec = FIGURES[number]
    directory = Path(directory) if directory is not None else motor_directory()
    motors = tuple(load_motor(directory / f"{name}.yaml") for name in spec.motors)
    frequencies = spec.frequencies()
    coefficients = motor_coefficients(list(motors))
    decoupled = decoupled_velocity(coefficients, frequencies)  # Eq (31)
    points = tuple(transition_points(coefficients, row) for row in range(len(motors)))
    crossovers = np.array([crossover_frequency(p) for p in points])
    ensemble = None
    if spec.monte_carlo is not None:
        (motor,) = motors
        setup = spec.monte_carlo
        ensemble = monte_carlo(motor, frequencies, count=setup.count, error=setup.error, seed=setup.seed,
                               model="coupled", tolerance=spec.tolerance, profile=profile)
        coupled, error = ensemble.nominal[None, :], ensemble.errors
    else:
        solved = profile(coefficients, frequencies, model="coupled", tolerance=spec.tolerance)
        coupled, error = solved.velocity, solved.error
    return FigureData(spec, motors, frequencies, coupled, decoupled, error, points, crossovers, ensemble)


def _number(value) -> str:
    return f"{value:.10g}" if isinstance(value, float) else str(value)


def write_csv(path: Path, header: list[str], rows) -> Path:
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(header)
        writer.writerows([_number(value) for value in row] for row in rows)
    return path


def write_figure(data: FigureData, directory: Path | str) -> list[Path]:
    """figN.csv, figN_points.csv (Figs. 5-7) and figN.png in ``directory``; returns the paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stem = f"fig{data.spec.number}"
    header, columns = data.table()
    written = [write_csv(directory / f"{stem}.csv", header, zip(*[np.asarray(c).tolist() for c in columns]))]
    points = data.point_table()
    if points is not None:
        written.append(write_csv(directory / f"{stem}_points.csv", *points))
    written.append(draw_figure(data, directory / f"{stem}.png"))
    return written


# ---------------------------------------------------------------------------------------------
# drawing


NUMERICS = dict(color="tab:green", linewidth=1.8)  # the paper's Figs. 5 and 6: numerics solid green
ANALYTIC = dict(color="tab:blue", linestyle="--", linewidth=1.4)  # analytic dashed blue
STAR = dict(linestyle="none", marker="*", markersize=13, color="tab:red", zorder=5)
# Figs. 3 and 4, top to bottom: single right-handed helix black, the banded profile red,
# single left-handed helix green (the paper's colours), intermediate stages in between
FAMILY_COLORS = ("black", "tab:blue", "tab:red", "tab:purple", "tab:green")
NUMERICS_LABEL = "numerics: coupled, Eq (18)"
ANALYTIC_LABEL = "analytic: decoupled, Eq (31)"


def turns_label(motor: Motor) -> str:
    """'$(n_1, n_2, n_3)$ = (4, 4.2, 1)', or 'single right-handed helix, $n$ = 8'."""
    turns = [f"{helix.turns:.3g}" for helix in motor.helices]
    if len(turns) == 1:
        hand = "right" if motor.helices[0].chirality > 0 else "left"
        return f"single {hand}-handed helix, $n$ = {turns[0]}"
    symbols = ", ".join(f"n_{i + 1}" for i in range(len(turns)))
    return f"$({symbols})$ = ({', '.join(turns)})"


def draw_figure(data: FigureData, path: Path | str) -> Path:
    """The figure as a PNG at ``path``."""
    draw = {FAMILY: _draw_family, COMPARISON: _draw_comparison, DESIGNS: _draw_designs,
            ENSEMBLE: _draw_ensemble}[data.spec.kind]
    return draw(data, Path(path))


def _style_legend(axes, **legend):
    axes.plot([], [], color="0.3", linewidth=1.6, label=NUMERICS_LABEL.split(": ")[1])
    axes.plot([], [], color="0.3", linestyle="--", linewidth=1.2, label=ANALYTIC_LABEL.split(": ")[1])
    axes.legend(**legend)


def _draw_family(data: FigureData, path: Path) -> Path:
    from tugwar_ros.plotting import new_axes, save

    figure, axes = new_axes(data.spec.title, width=7.6, height=5.2)
    for row, motor in enumerate(data.motors):
        color = FAMILY_COLORS[row % len(FAMILY_COLORS)]
        axes.plot(data.frequencies, data.coupled[row], color=color, linewidth=1.7, label=turns_label(motor))
        axes.plot(data.frequencies, data.decoupled[row], color=color, linestyle="--", linewidth=1.1)
    axes.set_xlim(0.0, data.spec.maximum_frequency)
    _style_legend(axes, fontsize="small", loc="upper right")
    return save(figure, path)


def _mark_points(axes, data: FigureData, row: int, annotate: bool) -> None:
    points = data.points[row]
    axes.plot(points.frequencies, points.velocities, label=r"transition points $(f_i, \hat U_i)$, Eqs (28, 32)",
              **STAR)
    if annotate:
        for i, (f, u) in enumerate(zip(points.frequencies, points.velocities)):
            # the first point sits where the curve leaves U = 0 to the right: label it up-left
            offset, align = ((-6, 6), ("right", "bottom")) if i == 0 else \
                ((8, -4), ("left", "top")) if u >= 0 else ((8, 4), ("left", "bottom"))
            axes.annotate(f"$f_{i + 1}$ = {f:.3f}\n$\\hat U_{i + 1}$ = {u:.3f}", (f, u), textcoords="offset points",
                          xytext=offset, ha=align[0], va=align[1], fontsize="x-small")
    crossover = data.crossovers[row]
    if data.spec.mark_crossover and np.isfinite(crossover):
        value = f" = {crossover:.3f}" if annotate else ""
        axes.plot([crossover], [0.0], linestyle="none", marker="o", markersize=7, markerfacecolor="white",
                  markeredgecolor="black", zorder=6, label=f"crossover $f_0${value}, Eq (37)")


def _draw_comparison(data: FigureData, path: Path) -> Path:
    from tugwar_ros.plotting import new_axes, save

    motor = data.motors[0]
    figure, axes = new_axes(f"{data.spec.title}, {turns_label(motor)}", width=7.6, height=5.2)
    axes.plot(data.frequencies, data.coupled[0], label=NUMERICS_LABEL, **NUMERICS)
    axes.plot(data.frequencies, data.decoupled[0], label=ANALYTIC_LABEL, **ANALYTIC)
    _mark_points(axes, data, 0, annotate=True)
    axes.set_xlim(0.0, data.spec.maximum_frequency)
    axes.legend(fontsize="small", loc="best")
    return save(figure, path)


def _draw_designs(data: FigureData, path: Path) -> Path:
    from tugwar_ros.plotting import new_grid, save

    columns = 3
    rows = -(-len(data.motors) // columns)
    figure, grid = new_grid(rows, columns, width=13.0, height=4.0 * rows + 0.6, title=data.spec.title,
                            sharex=True)
    for row, (motor, axes) in enumerate(zip(data.motors, grid.flat)):
        panel = motor.name.removeprefix(f"fig{data.spec.number}")
        axes.set_title(f"({panel}) {motor.name}: N = {motor.helix_count}")
        axes.plot(data.frequencies, data.decoupled[row], color="tab:blue", linewidth=1.8,
                  label="design: decoupled, Eq (31)")
        axes.plot(data.frequencies, data.coupled[row], color="tab:green", linewidth=1.1, label=NUMERICS_LABEL)
        _mark_points(axes, data, row, annotate=False)
        axes.set_xlim(0.0, data.spec.maximum_frequency)
        if row + columns < len(data.motors):  # a panel below shares this axis and labels it
            axes.set_xlabel("")
    for axes in list(grid.flat)[len(data.motors):]:
        axes.set_visible(False)
    legend = {}  # every kind of line or marker once, whichever panel has it
    for axes in grid.flat:
        for handle, label in zip(*axes.get_legend_handles_labels()):
            legend.setdefault(label, handle)
    figure.legend(legend.values(), legend.keys(), loc="outside lower center", ncols=len(legend), fontsize="small")
    return save(figure, path)


def _draw_ensemble(data: FigureData, path: Path) -> Path:
    from tugwar_ros.plotting import new_grid, save

    result, setup = data.ensemble, data.spec.monte_carlo
    title = (f"{data.spec.title}: {setup.count} realizations of {data.motors[0].name}, "
             rf"$3\sigma$ = {setup.error:g} $\times$ each design feature (seed {setup.seed})")
    figure, grid = new_grid(2, 1, width=8.0, height=7.0, title=title, sharex=True,
                            gridspec_kw={"height_ratios": (3, 1)})
    top, bottom = grid[:, 0]
    top.plot(data.frequencies, result.velocities.T, color="0.55", linewidth=0.4, alpha=0.45)
    top.plot([], [], color="0.55", linewidth=0.8, label="realizations (coupled, Eq 18)")
    top.plot(data.frequencies, result.mean, color="tab:blue", linewidth=1.8, label="ensemble mean")
    top.plot(data.frequencies, result.nominal, color="tab:red", linestyle="--", linewidth=1.4, label="design")
    top.set_xlabel("")
    top.legend(fontsize="small")
    bottom.plot(data.frequencies, result.wrong_way, color="black", linewidth=1.2)
    bottom.set_ylabel("wrong-way\nfraction")
    bottom.set_ylim(-0.03, 1.03)
    bottom.set_xlim(0.0, data.spec.maximum_frequency)
    return save(figure, path)
