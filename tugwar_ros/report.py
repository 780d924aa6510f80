"""``tugwar report FILE.mcap``: what a recording holds and what the experiment did.

One streaming pass over the lab topics (``field/frequency``, ``swimmers/true_poses``,
``swimmers/poses``, ``swimmers/<name>/pose`` and ``swimmers/<name>/goal``; decoded with rclpy, one
chunk in memory at a time) gives per motor its trajectory, goal and final error and the frequency
timeline.  Trajectories come from the truth (``swimmers/true_poses``, when the simulator's camera
recorded it), else from the measured ``swimmers/poses`` (fleet order from the saved lab file), else
from the per-motor pose topics; the summary says which (:mod:`tugwar_ros.analysis`).  From
``selector/status``: the selector's last mode (and why it failed), its decisions and how long after
their poses' stamps it made them.  Each motor's operating band (the
frequencies where it is the fastest motor, decoupled model Eq 31) is computed from the lab and
motor files saved in the recording and shaded on the timeline; a motor whose goal was not
published takes the goal of its fleet entry in the saved lab file.  Output: ``summary.json``,
``trajectories.png``, ``frequency.png`` and ``index.html`` in the output directory, and an
``info``-like text summary on stdout.  Times are log times (receive time, or the ROS clock when the
recorder ran with ``use_sim_time``) in seconds from the start of the recording.
"""

from __future__ import annotations

import html
import json
import math
import re
import sys
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tugwar_ros.analysis import MEASURED_POSES, TRUE_POSES, goal_error
from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.schema import load_yaml_text
from tugwar_ros.nodes.stamps import header_seconds
from tugwar_ros.recording import metadata as mcap_metadata
from tugwar_ros.recording import reader as mcap_reader

_POSE = re.compile(r"^(?:.*/)?swimmers/([^/]+)/pose$")
_GOAL = re.compile(r"^(?:.*/)?swimmers/([^/]+)/goal$")
_FREQUENCY = re.compile(r"^(?:.*/)?field/frequency$")
_POSE_ARRAY = re.compile(r"^(?:.*/)?swimmers/(poses|true_poses)$")
_STATUS = re.compile(r"^(?:.*/)?selector/status$")
MAX_STATUS_TEXT = 500  # characters of one recorded status value kept (a failure's reason fits)
SOURCES = {"true_poses": TRUE_POSES, "poses": MEASURED_POSES, "pose": "per-motor poses (swimmers/<name>/pose)"}
MAX_PLOT_POINTS = 20000


@dataclass
class MotorTrack:
    """Everything recorded about one motor."""
    name: str
    times: array = field(default_factory=lambda: array("d"))
    positions: array = field(default_factory=lambda: array("d"))  # x, y, z interleaved
    goal: tuple | None = None

    def position_matrix(self) -> np.ndarray:
        return np.frombuffer(self.positions, dtype=float).reshape(-1, 3) if len(self.positions) else np.zeros((0, 3))

    def final_error(self) -> float | None:
        if self.goal is None or not len(self.positions):
            return None
        return float(goal_error(self.position_matrix()[-1], self.goal))


@dataclass
class SelectorRecord:
    """What the selector said on ``selector/status``: its last summary status, and its decisions
    (one per ``decision_stamp_s``: the heartbeat repeats a decision under its stamp) with their
    latency, the status's stamp minus the stamp of the poses decided on (s of the selector's clock:
    the time the poses took to arrive and be decided on, and a camera's latency, for its frames are
    stamped at their exposure)."""
    last: dict = field(default_factory=dict)
    decisions: int = 0
    latency: array = field(default_factory=lambda: array("d"))
    previous_stamp: str = ""

    def add(self, message) -> None:
        status = next((status for status in message.status if status.name == "selector"), None)
        if status is None:
            return
        self.last = {value.key[:MAX_STATUS_TEXT]: value.value[:MAX_STATUS_TEXT] for value in status.values[:100]}
        stamp = self.last.get("decision_stamp_s", "")
        if not stamp or stamp == self.previous_stamp:
            return
        self.previous_stamp = stamp
        self.decisions += 1
        try:
            latency = header_seconds(message.header) - float(stamp)
        except ValueError:
            return
        if math.isfinite(latency):
            self.latency.append(latency)

    def summary(self) -> dict | None:
        """For summary.json; None when no selector status was recorded."""
        if not self.last:
            return None
        last = self.last

        def count(key):
            text = last.get(key, "")
            return int(text) if text.isdigit() and len(text) <= 15 else None

        latency = np.frombuffer(self.latency, dtype=float)
        return {
            "mode": last.get("mode", ""), "strategy": last.get("strategy", ""),
            "failure": last.get("failure", ""),
            "failed_motors": [name for name in last.get("failed_motors", "").split(",") if name],
            "stale_poses": count("stale_poses"), "rejected_poses": count("rejected_poses"),
            "decisions": self.decisions,
            "decision_latency_s": {"median": float(np.median(latency)), "p95": float(np.percentile(latency, 95)),
                                   "max": float(latency.max())} if latency.size else None,
        }


def selector_line(selector: dict | None) -> str:
    """One line on what the selector said last, for the report's text and HTML."""
    if selector is None:
        return "selector: no selector/status recorded"
    mode = selector["mode"] or "?"
    if mode == "failed":
        mode = f"failed: {selector['failure']}" + (f" ({', '.join(selector['failed_motors'])})"
                                                    if selector["failed_motors"] else "")
    line = f"selector: {mode}; {selector['decisions']} decisions"
    latency = selector["decision_latency_s"]
    if latency is not None:
        line += (f", {latency['median'] * 1e3:.1f} ms after their poses' stamps (p95 {latency['p95'] * 1e3:.1f} ms, "
                 f"max {latency['max'] * 1e3:.1f} ms)")
    if selector["stale_poses"]:
        line += f"; {selector['stale_poses']} stale poses skipped"
    return line


@dataclass
class Experiment:
    motors: dict = field(default_factory=dict)
    frequency_times: array = field(default_factory=lambda: array("d"))
    frequencies: array = field(default_factory=lambda: array("d"))
    bands: dict = field(default_factory=dict)  # motor -> list of (low Hz, high Hz)
    unreadable: mcap_reader.ReadDamage = field(default_factory=mcap_reader.ReadDamage)  # damaged chunks skipped
    source: str = ""  # where the trajectories come from (SOURCES)
    foreign_poses: int = 0  # pose arrays whose length does not match the fleet
    non_finite: int = 0  # frequencies, poses and goals with a NaN or infinite number, left out
    selector: SelectorRecord = field(default_factory=SelectorRecord)


def _track(experiment: Experiment, name: str) -> MotorTrack:
    if name not in experiment.motors:
        experiment.motors[name] = MotorTrack(name)
    return experiment.motors[name]


def read_experiment(path, summary: mcap_reader.RecordingSummary, names=()) -> Experiment:
    """Stream the lab topics of the recording into an Experiment; ``names`` (the fleet, in order)
    map the poses of ``swimmers/poses`` and ``swimmers/true_poses`` to motors."""
    from rclpy.serialization import deserialize_message

    from tugwar_ros.recording.schema import check_schema, message_class

    experiment = Experiment()
    kinds = {}
    for topic in summary.topics:
        for kind, pattern, type_name in (("pose", _POSE, "geometry_msgs/msg/PoseStamped"),
                                         ("goal", _GOAL, "geometry_msgs/msg/PointStamped"),
                                         ("frequency", _FREQUENCY, "std_msgs/msg/Float64"),
                                         ("array", _POSE_ARRAY, "geometry_msgs/msg/PoseArray"),
                                         ("status", _STATUS, "diagnostic_msgs/msg/DiagnosticArray")):
            match = pattern.match(topic.topic)
            if match and topic.type_name == type_name:
                check_schema(topic.topic, topic.type_name, topic.schema_encoding, topic.schema_data)
                kinds[topic.topic] = (kind, match.group(1) if match.groups() else None, message_class(type_name))
    if not names:
        kinds = {topic: kind for topic, kind in kinds.items() if kind[0] != "array"}
    if not kinds:
        return experiment
    sources = {key: {} for key in SOURCES}  # source -> name -> MotorTrack
    start = summary.start_time
    for message in mcap_reader.iter_messages(path, topics=list(kinds), damage=experiment.unreadable):
        kind, name, message_type = kinds[message.topic]
        try:
            decoded = deserialize_message(message.data, message_type)
        except Exception as error:  # noqa: BLE001 - bytes that do not match the schema
            raise TugwarInputError(f"{path}: a {message.type_name} message on {message.topic} does not decode "
                                   f"({type(error).__name__})") from None
        seconds = (message.log_time - start) / 1e9
        if kind == "status":
            experiment.selector.add(decoded)
            continue
        if kind == "frequency":
            values = (decoded.data,)
        elif kind == "pose":
            position = decoded.pose.position
            values = (position.x, position.y, position.z)
        elif kind == "array":
            if len(decoded.poses) != len(names):
                experiment.foreign_poses += 1
                continue
            values = tuple(v for pose in decoded.poses for v in (pose.position.x, pose.position.y, pose.position.z))
        else:
            values = (decoded.point.x, decoded.point.y, decoded.point.z)
        if not all(math.isfinite(value) for value in values):  # the summary stays valid JSON, the plots finite
            experiment.non_finite += 1
            continue
        if kind == "frequency":
            experiment.frequency_times.append(seconds)
            experiment.frequencies.append(decoded.data)
        elif kind == "pose":
            track = sources["pose"].setdefault(name, MotorTrack(name))
            track.times.append(seconds)
            track.positions.extend(values)
        elif kind == "array":
            for row, motor in enumerate(names):
                track = sources[name].setdefault(motor, MotorTrack(motor))
                track.times.append(seconds)
                track.positions.extend(values[3 * row:3 * row + 3])
        else:
            _track(experiment, name).goal = values
    for key in SOURCES:  # the truth where recorded, else what was measured
        if sources[key]:
            goals = {name: track.goal for name, track in experiment.motors.items()}
            experiment.motors = sources[key]
            for name, goal in goals.items():
                _track(experiment, name).goal = goal
            experiment.source = SOURCES[key]
            break
    return experiment


def lab_names(lab_text: bytes) -> list[str]:
    """The fleet's names, in order, from the saved lab file (empty if it does not parse)."""
    try:
        lab = load_yaml_text(lab_text, "recorded lab") or {}
    except TugwarInputError:
        return []
    fleet = lab.get("fleet", []) if isinstance(lab, dict) else []
    if not isinstance(fleet, list):
        return []
    names = [member.get("name") for member in fleet if isinstance(member, dict)]
    return [name for name in names if isinstance(name, str)] if len(names) == len(fleet) else []


def apply_lab_goals(experiment: Experiment, lab_text: bytes) -> None:
    """Motors without a recorded ``goal`` topic take the goal of their fleet entry in the saved lab file."""
    try:
        lab = load_yaml_text(lab_text, "recorded lab file") or {}
    except TugwarInputError:
        return
    fleet = lab.get("fleet", []) if isinstance(lab, dict) else []
    for member in fleet if isinstance(fleet, list) else []:
        name = member.get("name") if isinstance(member, dict) else None
        if not isinstance(name, str) or name not in experiment.motors:
            continue
        track = experiment.motors[name]
        goal = member.get("goal")
        if track.goal is None and isinstance(goal, (list, tuple)) and len(goal) == 3:
            try:
                values = tuple(float(value) for value in goal)
            except (TypeError, ValueError, OverflowError):  # a 400-digit integer too
                continue
            if all(math.isfinite(value) for value in values):
                track.goal = values


def recorded_selector_values(metadata: dict) -> dict:
    """The selector's recorded parameters as parsed YAML values (empty if none was recorded)."""
    values = {}
    for name, texts in metadata.items():
        if name.startswith(mcap_metadata.PARAMETERS_PREFIX + "/") and name.rsplit("/", 1)[-1] == "selector":
            for key, text in texts.items():
                try:
                    values[key] = load_yaml_text(text, "recorded parameter")
                except TugwarInputError:
                    continue
    return values


def recorded_selector_numbers(metadata: dict, zero_allowed=("robustness",)) -> dict:
    """The selector's recorded parameters that parse as finite numbers > 0 (>= 0 for those in
    ``zero_allowed``); empty if none was recorded."""
    numbers = {}
    for key, raw in recorded_selector_values(metadata).items():
        if isinstance(raw, bool):
            continue
        try:
            value = float(raw)
        except (TypeError, ValueError, OverflowError):
            continue
        if np.isfinite(value) and (value > 0 or (value == 0 and key in zero_allowed)):
            numbers[key] = value
    return numbers


def selector_band_settings(metadata: dict) -> dict:
    """The selector parameters that fix its operating bands, as recorded (its defaults where the
    recording holds no selector, or a value does not parse as a number)."""
    from tugwar_ros.control import Settings
    from tugwar_ros.control.planner import LIMITS
    from tugwar_ros.control.tables import DEFAULT_FREQUENCY_RESOLUTION, DEFAULT_MAX_FREQUENCY, DEFAULT_MIN_SELECTIVITY
    from tugwar_ros.model import MODELS

    defaults = Settings()
    settings = {"max_frequency": DEFAULT_MAX_FREQUENCY, "frequency_resolution": DEFAULT_FREQUENCY_RESOLUTION,
                "min_selectivity": DEFAULT_MIN_SELECTIVITY, "robustness": defaults.robustness}
    recorded = recorded_selector_numbers(metadata)
    result = {key: recorded.get(key, default) for key, default in settings.items()}
    model = recorded_selector_values(metadata).get("model")
    result["model"] = model if isinstance(model, str) and model in MODELS else defaults.model
    result["robustness"] = min(result["robustness"], LIMITS["robustness"][1])  # the selector's own range
    return result


def lab_from_attachments(attachments: dict):
    """The lab saved in a recording (``lab/<name>``, its motors from ``motors/<name>``), parsed in
    memory: a name from the file never becomes a path.  None if the recording saved no lab."""
    from pathlib import PurePosixPath

    from tugwar_ros.io.lab_file import lab_from_mapping
    from tugwar_ros.io.motor_file import motor_from_mapping

    lab_names = sorted(name for name in attachments if name.startswith(mcap_metadata.LAB_PREFIX))
    if not lab_names:
        return None
    lab_name = lab_names[0]
    motors = {name[len(mcap_metadata.MOTOR_PREFIX):]: data for name, data in attachments.items()
              if name.startswith(mcap_metadata.MOTOR_PREFIX)}

    def motor_loader(value, where):
        if isinstance(value, str) and value.strip():
            base = PurePosixPath(value).name
            # the lab's own text for it (recordings since motors/<value>), else, in older ones, its file
            # name or a shipped motor's name (fig5 -> fig5.yaml)
            for candidate in (value, base, f"{base}.yaml"):
                if candidate in motors:
                    label = f"recorded {mcap_metadata.MOTOR_PREFIX}{candidate}"
                    return Path(candidate), motor_from_mapping(load_yaml_text(motors[candidate], label), label)
        raise TugwarInputError(f"{where}: motor = {str(value)[:80]!r} is not among the recording's motor "
                               f"attachments ({', '.join(sorted(motors)) or 'none'})")

    label = f"recorded {lab_name}"
    return lab_from_mapping(load_yaml_text(attachments[lab_name], label), Path(label), motor_loader=motor_loader)


def goal_tolerance(metadata: dict) -> float:
    """The selector's goal_tolerance as recorded (its default where the recording holds none), m."""
    from tugwar_ros.control import Settings

    return recorded_selector_numbers(metadata).get("goal_tolerance", Settings().goal_tolerance)


def operating_bands(attachments: dict, names, max_frequency: float, frequency_resolution: float,
                    min_selectivity: float, robustness: float = 0.0, model: str = "decoupled") -> dict:
    """Per fleet member: its operating band (Hz, both senses of rotation) as the selector logs it at
    start (:func:`tugwar_ros.control.tables.operating_band`, the widest run with selectivity >=
    min_selectivity in its ``model``'s table up to max_frequency, robust to +-``robustness`` x F),
    from the lab and motor files saved in the recording."""
    from tugwar_ros.control.tables import check_table_size, operating_band, robust_table, velocity_table

    lab = lab_from_attachments(attachments)
    if lab is None or len(lab.fleet) < 2:
        return {}
    try:  # the selector's own bound: a recording's settings cannot make the table take gigabytes
        check_table_size(max_frequency, frequency_resolution, len(lab.fleet))
    except TugwarInputError as error:
        raise TugwarInputError(f"the recorded selector settings: {error}") from None
    table = robust_table(velocity_table(lab.motors, lab.characteristic_frequency, lab.length_scale,
                                        lab.reference_field, max_frequency, frequency_resolution, model), robustness)
    bands = {}
    for row, name in enumerate(lab.names):
        low, high, _ = operating_band(table, row, min_selectivity)
        if name in names and np.isfinite(low):
            bands[name] = [(-high, -low), (low, high)]  # U(-F) = -U(F): the same band turning the other way
    return bands


def format_bands(ranges) -> str:
    """``1.01..1.88, 2.06..2.69 Hz`` (signed; negative: the other sense of rotation)."""
    if not ranges:
        return "n/a"
    return ", ".join(f"{low:.2f}..{high:.2f}" for low, high in ranges) + " Hz"


def _decimate(times, values):
    times = np.frombuffer(times, dtype=float) if isinstance(times, array) else np.asarray(times)
    step = max(len(times) // MAX_PLOT_POINTS, 1)
    return times[::step], values[::step]


def plot_report(experiment: Experiment, out: Path) -> list[Path]:
    """trajectories.png and frequency.png (only those with data)."""
    from tugwar_ros.plotting import legend, plt, save

    written = []
    colors = {name: f"C{index}" for index, name in enumerate(sorted(experiment.motors))}
    if experiment.motors:
        all_positions = np.vstack([track.position_matrix() for track in experiment.motors.values()])
        axis = int(np.argmax(np.ptp(all_positions, axis=0))) if len(all_positions) else 2
        figure, axes = plt.subplots(figsize=(8, 4.5))
        for name in sorted(experiment.motors):
            track = experiment.motors[name]
            times, positions = _decimate(track.times, track.position_matrix()[:, axis] * 1e6)
            axes.plot(times, positions, color=colors[name], label=name)
            if track.goal is not None:
                axes.axhline(track.goal[axis] * 1e6, color=colors[name], linestyle="--", linewidth=0.8)
        axes.set_xlabel("time (s)")
        axes.set_ylabel(f"position {'xyz'[axis]} (µm); dashed: goal")
        axes.set_title(f"motor trajectories ({experiment.source})" if experiment.source else "motor trajectories")
        legend(axes, len(experiment.motors), loc="best")
        axes.grid(True, alpha=0.3)
        figure.tight_layout()
        written.append(save(figure, out / "trajectories.png"))
    if len(experiment.frequencies):
        figure, axes = plt.subplots(figsize=(8, 4.5))
        for name, ranges in sorted(experiment.bands.items()):
            for index, (low, high) in enumerate(ranges):
                axes.axhspan(low, high, color=colors.get(name, "grey"), alpha=0.15,
                             label=f"{name} band" if index == 0 else None)
        times, values = _decimate(experiment.frequency_times, np.frombuffer(experiment.frequencies, dtype=float))
        axes.plot(times, values, color="black", linewidth=1.0, label="field frequency")
        axes.set_xlabel("time (s)")
        axes.set_ylabel("frequency (Hz, signed)")
        axes.set_title("field frequency; shaded: each motor's operating band")
        legend(axes, len(experiment.bands) + 1, "bands and the field frequency", loc="best")
        axes.grid(True, alpha=0.3)
        figure.tight_layout()
        written.append(save(figure, out / "frequency.png"))
    return written


def summary_text(summary: mcap_reader.RecordingSummary) -> str:
    """``ros2 bag info``-like text."""
    lines = [
        f"Files:             {summary.path}",
        f"Bag size:          {summary.size_bytes / 1024:.1f} KiB",
        f"Storage id:        mcap (profile {summary.profile}, {summary.library})",
        f"Duration:          {summary.duration_seconds:.3f}s",
        f"Start:             {summary.start_time / 1e9:.3f}",
        f"End:               {summary.end_time / 1e9:.3f}",
        f"Messages:          {summary.message_count} (from {summary.count_source.value})",
        f"Chunks:            {summary.chunk_count} ({summary.compression})",
        "Topic information:",
    ]
    for topic in summary.topics:
        lines.append(f"  {topic.topic} | {topic.type_name} | count {topic.message_count} | "
                     f"{topic.rate(summary.duration_seconds):.1f} Hz")
    return "\n".join(lines)


def build_report(path, out=None) -> dict:
    """Write the report files into ``out`` (default: ``<file>_report/``); return the summary dict."""
    summary = mcap_reader.read_summary(path)
    out = Path(out) if out else summary.path.with_name(summary.path.stem + "_report")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise TugwarInputError(f"--out {out}: {error.strerror or error}") from None
    metadata = mcap_reader.read_metadata(path)
    attachments = mcap_reader.read_attachments(path)
    lab = [name for name in attachments if name.startswith(mcap_metadata.LAB_PREFIX)]
    experiment = read_experiment(path, summary, lab_names(attachments[lab[0]]) if lab else ())
    if lab:
        apply_lab_goals(experiment, attachments[lab[0]])
    if lab and experiment.motors:
        try:  # the selector's own bands, whatever frequencies this run happened to visit
            experiment.bands = operating_bands(attachments, set(experiment.motors), **selector_band_settings(metadata))
        except TugwarInputError as error:  # the saved lab no longer loads: report without bands, say why
            print(f"tugwar report: warning: no operating bands: {error}", file=sys.stderr)
            experiment.bands = {}
    if experiment.non_finite:
        print(f"tugwar report: warning: left out {experiment.non_finite} messages with a NaN or infinite frequency, "
              "position or goal", file=sys.stderr)
    if experiment.unreadable:
        print(f"tugwar report: warning: {experiment.unreadable.describe()} (the report shows the rest; "
              f"`tugwar recover` rewrites the file from its intact chunks)", file=sys.stderr)
    images = plot_report(experiment, out)
    result = {
        "file": str(summary.path), "size_bytes": summary.size_bytes, "duration_s": summary.duration_seconds,
        "start_time_ns": summary.start_time, "end_time_ns": summary.end_time,
        "message_count": summary.message_count, "chunk_count": summary.chunk_count,
        "damaged_chunks": experiment.unreadable.damaged_chunks,
        "unreadable_messages": experiment.unreadable.unreadable_messages,
        "compression": summary.compression, "profile": summary.profile,
        "topics": [{"topic": t.topic, "type": t.type_name, "count": t.message_count,
                    "rate_hz": t.rate(summary.duration_seconds)} for t in summary.topics],
        "run": metadata.get(mcap_metadata.RUN_METADATA, {}),
        "attachments": sorted(attachments),
        "parameters": {name[len(mcap_metadata.PARAMETERS_PREFIX):]: values for name, values in metadata.items()
                       if name.startswith(mcap_metadata.PARAMETERS_PREFIX + "/")},
        "motors": {},
        "bands_hz": {name: ranges for name, ranges in experiment.bands.items()},
        "images": [image.name for image in images],
        "positions_source": experiment.source,
        "foreign_poses": experiment.foreign_poses,
        "non_finite_messages": experiment.non_finite,
        "goal_tolerance_m": goal_tolerance(metadata),
        "selector": experiment.selector.summary(),
    }
    for name, track in sorted(experiment.motors.items()):
        positions = track.position_matrix()
        error = track.final_error()  # None without a goal or without poses
        result["motors"][name] = {
            "samples": len(track.times),
            "start_m": positions[0].tolist() if len(positions) else None,
            "final_m": positions[-1].tolist() if len(positions) else None,
            "goal_m": list(track.goal) if track.goal is not None else None,
            "final_error_m": error,
            "reached": (error <= result["goal_tolerance_m"]) if error is not None else None,
        }
    summary_json = json.dumps(result, indent=2, allow_nan=False) + "\n"  # strict JSON: no NaN from a recording
    for name, text in (("summary.json", summary_json), ("index.html", _html(summary, result))):
        try:
            (out / name).write_text(text)
        except OSError as error:
            raise TugwarInputError(f"cannot write {out / name}: {error.strerror or error}") from None
    return result


def _html(summary: mcap_reader.RecordingSummary, result: dict) -> str:
    def cell(value):
        if isinstance(value, float):
            return f"{value:.6g}"
        if isinstance(value, list):
            return ", ".join(f"{v:.3g}" if isinstance(v, float) else html.escape(str(v)) for v in value)
        return html.escape("" if value is None else str(value))

    topic_rows = "".join(f"<tr><td>{cell(t['topic'])}</td><td>{cell(t['type'])}</td><td>{t['count']}</td>"
                         f"<td>{t['rate_hz']:.1f}</td></tr>" for t in result["topics"])
    motor_rows = "".join(
        f"<tr><td>{cell(name)}</td><td>{cell(m['start_m'])}</td><td>{cell(m['goal_m'])}</td><td>{cell(m['final_m'])}</td>"
        f"<td>{cell(m['final_error_m'])}</td><td>{cell(format_bands(result['bands_hz'].get(name)))}</td></tr>"
        for name, m in result["motors"].items())
    run_rows = "".join(f"<tr><td>{cell(k)}</td><td>{cell(v)}</td></tr>" for k, v in result["run"].items())
    parameter_rows = "".join(f"<tr><td>{cell(node)}</td><td>{cell(name)}</td><td>{cell(value)}</td></tr>"
                             for node, values in sorted(result["parameters"].items())
                             for name, value in sorted(values.items()))
    images = "".join(f'<p><img src="{html.escape(name)}" alt="{html.escape(name)}"></p>' for name in result["images"])
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>tugwar report: {html.escape(summary.path.name)}</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px}}</style>
</head><body>
<h1>{html.escape(summary.path.name)}</h1>
<p>{summary.duration_seconds:.3f} s, {summary.message_count} messages, {summary.chunk_count} chunks
({html.escape(summary.compression)}),
{summary.size_bytes / 1024:.1f} KiB</p>
<p>{html.escape(selector_line(result["selector"]))}</p>
<h2>Topics</h2><table><tr><th>topic</th><th>type</th><th>count</th><th>rate (Hz)</th></tr>{topic_rows}</table>
<h2>Motors</h2><table><tr><th>motor</th><th>start (m)</th><th>goal (m)</th><th>final (m)</th>
<th>final error (m)</th><th>band (Hz)</th></tr>{motor_rows}</table>
{images}
<h2>Run</h2><table>{run_rows}</table>
<h2>Node parameters</h2><table><tr><th>node</th><th>parameter</th><th>value</th></tr>{parameter_rows}</table>
<p>Attachments: {cell(result["attachments"])}</p>
</body></html>
"""
