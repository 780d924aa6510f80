"""``tugwar lab``: the whole experiment in one process, in sim time.

The field generator, the swimmer simulator and the selector (built by :func:`build_lab_nodes`, the
one place that lists the lab's nodes) and, unless ``--no-record``, the recorder spin in one
executor, over DDS on this machine.  The recorder writes every topic of the run to one MCAP file
(``runs/<date-time>.mcap`` or ``--record FILE``) with the lab file, the motor files and every
node's parameters.  A small observer node records poses, frequency and the selector's
status; at the end a table per motor is printed (start, goal, final, error, time, largest drift
while another motor was selected), optionally with a plot and a JSON of the results.
Each node takes its parameters from ``config/<node>_params.yaml`` (the same files
``--ros-args --params-file`` uses), then sim time and the options given here.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tugwar_ros.errors import TugwarInputError

NODE_NAMES = ("field_generator", "swimmer_simulator", "selector")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "lab", help="run the ROS lab (field generator, simulator, selector) to the goals",
        description="Run the three lab nodes in one process, in sim time, until the selector has brought "
                    "every motor to its goal; print a table per motor.")
    parser.add_argument("--lab", metavar="LAB.yaml", default=None,
                        help="lab file: fleet, goals, scales (default: the shipped config/lab.yaml)")
    parser.add_argument("--time-scale", type=float, default=10.0, metavar="X",
                        help="sim seconds per wall second (default: 10)")
    parser.add_argument("--timeout", type=float, default=120.0, metavar="S",
                        help="give up after this many wall seconds (default: 120)")
    parser.add_argument("--model", choices=("decoupled", "coupled"), default=None,
                        help="the selector's velocity model (default: from selector_params.yaml)")
    parser.add_argument("--params-dir", metavar="DIR", default=None,
                        help="directory of <node>_params.yaml files (default: the shipped config/)")
    parser.add_argument("--plot", metavar="FILE.png", help="plot positions and frequency against time")
    parser.add_argument("--json", metavar="FILE.json", help="write the results as JSON")
    recording = parser.add_mutually_exclusive_group()
    recording.add_argument("--record", metavar="FILE.mcap", default="",
                           help="record the run here (default: runs/<date-time>.mcap)")
    recording.add_argument("--no-record", action="store_true", help="do not record the run")
    parser.add_argument("--live", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                        help="watch the run in Foxglove: a WebSocket server on 127.0.0.1:PORT (default PORT: 8765)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS domain id (default: ROS_DOMAIN_ID or 0); discovery is LOCALHOST unless "
                             "ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise")
    parser.set_defaults(func=run)


@dataclass
class Recording:
    """What the observer saw, in sim time."""

    time: list = field(default_factory=list)
    positions: list = field(default_factory=list)  # (M, 3) m per sample
    frequency_time: list = field(default_factory=list)
    frequency: list = field(default_factory=list)
    selected: list = field(default_factory=list)  # selected motor name ('' if none) per pose sample
    mode: str = "waiting"
    reached_time: dict = field(default_factory=dict)


def make_observer(context, recording: Recording, names: list[str]):
    """A node that records swimmers/poses, field/frequency and selector/status."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseArray
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    # hidden (a leading '_'): not a lab node, so the recorder does not save its parameters as one
    node = Node("_lab_observer", context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])
    state = {"selected": ""}

    def on_poses(message):
        recording.time.append(message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec)
        recording.positions.append([(p.position.x, p.position.y, p.position.z) for p in message.poses])
        recording.selected.append(state["selected"] if recording.mode == "moving" else "")

    def on_frequency(message):
        recording.frequency_time.append(node.get_clock().now().nanoseconds * 1e-9)
        recording.frequency.append(message.data)

    def on_status(message):
        for status in message.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == "selector":
                recording.mode = values.get("mode", "")
                state["selected"] = values.get("selected", "")
            elif status.name.startswith("selector/"):
                try:
                    recording.reached_time[status.name.split("/", 1)[1]] = float(values.get("reached_time_s", "nan"))
                except ValueError:
                    pass

    node.create_subscription(PoseArray, "swimmers/poses", on_poses, 50)
    node.create_subscription(Float64, "field/frequency", on_frequency, 50)
    node.create_subscription(DiagnosticArray, "selector/status", on_status, 50)
    return node


def node_parameters(node_name: str, params_dir: Path, extra: dict) -> list:
    from tugwar_ros.nodes.parameters import overrides, parameters_from_file

    path = params_dir / f"{node_name}_params.yaml"
    loaded = parameters_from_file(path, node_name) if path.is_file() else []
    extra_names = set(extra)
    return [p for p in loaded if p.name not in extra_names] + overrides(extra)


def build_lab_nodes(context, lab, *, time_scale: float = 10.0, params_dir: Path | None = None,
                    selector_overrides: dict | None = None, extra_nodes=()) -> list:
    """The lab's nodes, in sim time, sharing ``context`` and the parsed ``lab``.

    This is the one list of the lab's nodes; ``tugwar lab`` adds them all to one executor.
    ``extra_nodes`` are callables ``factory(context, sim_parameters) -> Node`` appended after the
    three (the hook for a recorder: ``sim_parameters`` is ``{"use_sim_time": True}``).
    """
    from tugwar_ros.io.paths import config_directory
    from tugwar_ros.nodes.field_generator import FieldGenerator
    from tugwar_ros.nodes.selector import Selector
    from tugwar_ros.nodes.swimmer_simulator import SwimmerSimulator

    params_dir = Path(params_dir) if params_dir else config_directory()
    sim = {"use_sim_time": True}
    axis = [float(v) for v in lab.rotation_axis]
    lab_file = str(lab.path)
    return [
        FieldGenerator(context=context, parameter_overrides=node_parameters(
            "field_generator", params_dir, {**sim, "rotation_axis": axis, "amplitude": lab.reference_field})),
        SwimmerSimulator(lab=lab, context=context, parameter_overrides=node_parameters(
            "swimmer_simulator", params_dir, {**sim, "time_scale": float(time_scale), "lab_file": lab_file,
                                              "clock_rate": lab_clock_rate(time_scale)})),
        Selector(lab=lab, context=context, parameter_overrides=node_parameters(
            "selector", params_dir, {**sim, "lab_file": lab_file, **(selector_overrides or {})})),
    ] + [factory(context, dict(sim)) for factory in extra_nodes]


def lab_clock_rate(time_scale: float) -> float:
    """/clock ticks per wall second for ``time_scale``: 50 per sim second (at most 1000 per wall second).

    In sim time a timer fires at most once per /clock tick, so 50 Hz topics need 50 ticks per sim
    second, or the 200 Hz field samples and 50 Hz poses are recorded at 10 Hz (x10, 100 Hz ticks).
    """
    return float(min(1000.0, max(100.0, 50.0 * time_scale)))


def recorder_factory(lab, output: str):
    """The hook for :func:`build_lab_nodes`: a recorder of every topic, in sim time, with the lab saved."""

    def make(context, sim_parameters):
        from rclpy.parameter import Parameter

        from tugwar_ros.nodes.recorder import RecorderNode

        overrides = [Parameter(name, value=value) for name, value in sim_parameters.items()]
        overrides += [Parameter("lab_file", value=str(lab.path)), Parameter("output", value=output)]
        return RecorderNode(context=context, parameter_overrides=overrides)

    return make


def largest_drift(times: np.ndarray, axial: np.ndarray, selected: list[str], names: list[str]) -> np.ndarray:
    """Per motor: the largest |displacement| within one interval while another motor was selected, m."""
    drift = np.zeros(len(names))
    for row, name in enumerate(names):
        anchor = None
        current = None
        for k, who in enumerate(selected):
            if who and who != name:
                if who != current or anchor is None:
                    anchor, current = axial[k, row], who
                drift[row] = max(drift[row], abs(axial[k, row] - anchor))
            else:
                anchor, current = None, None
    return drift


MAX_DOMAIN_ID = 232  # ROS 2 domain ids: 0..232 (0..101 leave Linux's ephemeral ports alone)


def check_lab_arguments(args) -> None:
    """One line for a bad --domain-id, --params-dir, --json or --plot, before anything starts."""
    import os

    from tugwar_ros.cli.output import check_outputs

    if args.domain_id is not None and not 0 <= args.domain_id <= MAX_DOMAIN_ID:
        raise TugwarInputError(f"--domain-id = {args.domain_id} is out of range; allowed: 0..{MAX_DOMAIN_ID}")
    if args.params_dir is not None and not Path(args.params_dir).is_dir():
        raise TugwarInputError(f"--params-dir {args.params_dir}: no such directory; allowed: a directory of "
                               "<node>_params.yaml files")
    environment = os.environ.get("ROS_DOMAIN_ID", "")
    if args.domain_id is None and environment and not (environment.isdigit() and int(environment) <= MAX_DOMAIN_ID):
        raise TugwarInputError(f"ROS_DOMAIN_ID = {environment[:20]!r} is invalid; allowed: 0..{MAX_DOMAIN_ID}")
    check_outputs(args)


def run(args) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from tugwar_ros.io.lab_file import load_lab

    if not (math.isfinite(args.time_scale) and 0.01 <= args.time_scale <= 1000):
        raise TugwarInputError(f"--time-scale = {args.time_scale!r} is out of range; allowed: 0.01 .. 1000")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise TugwarInputError(f"--timeout = {args.timeout!r} is out of range; allowed: > 0 s")
    check_lab_arguments(args)
    lab = load_lab(args.lab)
    missing = [m.name for m in lab.fleet if m.goal is None]
    if missing:
        raise TugwarInputError(f"{lab.path}: motor '{missing[0]}' has no goal; allowed: every fleet entry with a "
                               "goal for `tugwar lab`")
    import os

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = args.domain_id if args.domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    from rclpy.signals import SignalHandlerOptions

    from tugwar_ros.signals import StopSignals

    context = rclpy.Context()
    # no rclpy signal handler: SIGINT, SIGTERM and SIGHUP stop the spin loop below (StopSignals),
    # the recording is finished, and further signals are ignored while the lab is torn down
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    nodes, executor, recorder = [], None, None
    recording = Recording()
    stop = StopSignals()
    try:
        stop.__enter__()
        selector_overrides = {"model": args.model} if args.model else {}
        recorders = [] if args.no_record else [recorder_factory(lab, args.record)]
        if args.live is not None:
            from tugwar_ros.live import check_port
            from tugwar_ros.nodes.live_view import live_view_factory

            recorders.append(live_view_factory(check_port(args.live)))
        nodes = build_lab_nodes(context, lab, time_scale=args.time_scale, params_dir=args.params_dir,
                                selector_overrides=selector_overrides, extra_nodes=recorders)
        from tugwar_ros.nodes.recorder import RecorderNode

        recorder = next((node for node in nodes if isinstance(node, RecorderNode)), None)
        if recorder is not None:
            for node in nodes:
                if node is not recorder:
                    recorder.add_node_parameters(node)
        nodes.append(make_observer(context, recording, lab.names))
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        start = time.monotonic()
        from tugwar_ros.nodes.swimmer_simulator import SwimmerSimulator

        simulator = next(node for node in nodes if isinstance(node, SwimmerSimulator))
        while (recording.mode != "done" and time.monotonic() - start < args.timeout and not stop.received
               and not (recorder is not None and recorder.failed)):
            executor.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - start
        finished = recording.mode == "done"
        sim_time = simulator.now
        stop.teardown()
        if recorder is not None:
            recorder.raise_if_failed()  # disk full: the file finished as far as possible, one line
            recorder.close()
            print(f"tugwar lab: recorded {recorder.message_count} messages to {recorder.output_path} "
                  f"(tugwar report {recorder.output_path})", file=sys.stderr)
        if stop.received:
            print("tugwar lab: interrupted" if stop.name == "SIGINT" else f"tugwar lab: stopped by {stop.name}",
                  file=sys.stderr)
            return stop.exit_status
    except (KeyboardInterrupt, ExternalShutdownException):
        print("tugwar lab: interrupted", file=sys.stderr)
        return 130
    finally:
        stop.teardown()
        if recorder is not None:
            recorder.close()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
        stop.__exit__(None, None, None)
    return report(args, lab, recording, finished, wall, sim_time)


def report(args, lab, recording: Recording, finished: bool, wall: float, sim_time: float) -> int:
    names = lab.names
    if not recording.positions:
        raise TugwarInputError("tugwar lab: no poses were received; is DDS working on this machine?")
    times = np.asarray(recording.time)
    positions = np.asarray(recording.positions)
    axis = lab.rotation_axis
    axial = positions @ axis
    start, goal = lab.positions() @ axis, lab.goals() @ axis
    final = axial[-1]
    error = np.linalg.norm(positions[-1] - lab.goals(), axis=1)
    drift = largest_drift(times, axial, recording.selected, names)
    rows = []
    print(f"{'motor':<10} {'start um':>9} {'goal um':>9} {'final um':>9} {'error um':>9} {'time s':>8} "
          f"{'drift um':>9}")
    for row, name in enumerate(names):
        reached = recording.reached_time.get(name, math.nan)
        rows.append({"name": name, "start_m": float(start[row]), "goal_m": float(goal[row]),
                     "final_m": float(final[row]), "error_m": float(error[row]),
                     "time_s": float(reached) if math.isfinite(reached) else None,
                     "largest_drift_m": float(drift[row])})
        print(f"{name:<10} {start[row] * 1e6:9.2f} {goal[row] * 1e6:9.2f} {final[row] * 1e6:9.2f} "
              f"{error[row] * 1e6:9.3f} {reached:8.2f} {drift[row] * 1e6:9.3f}")
    verdict = "every motor at its goal" if finished else f"NOT finished within --timeout {args.timeout:g} s"
    print(f"{verdict}: {sim_time:.1f} s of sim time in {wall:.1f} s wall (x{sim_time / max(wall, 1e-9):.1f})")
    if args.json:
        from tugwar_ros.cli.output import emit, json_text

        emit(json_text({"lab": str(lab.path), "finished": finished, "sim_time_s": sim_time, "wall_time_s": wall,
                        "motors": rows, "time_s": times, "positions_m": positions,
                        "frequency_time_s": recording.frequency_time, "frequency_hz": recording.frequency}),
             args.json)
    if args.plot:
        plot_lab(args.plot, times, axial, goal, names, recording)
    return 0 if finished else 1


def plot_lab(path, times, axial, goal, names, recording: Recording) -> None:
    """Positions along the axis and the field frequency against sim time."""
    from tugwar_ros.plotting import plt, save

    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 5.6), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, name in enumerate(names):
        color = colors[row % len(colors)]
        top.plot(times, axial[:, row] * 1e6, color=color, label=name)
        top.axhline(goal[row] * 1e6, color=color, linestyle=":", linewidth=1.0)
    top.set_ylabel("position along the axis (um)")
    top.legend(fontsize="small")
    top.set_title("tugwar lab: selective control in closed loop")
    bottom.plot(recording.frequency_time, recording.frequency, color="0.2", linewidth=1.0)
    bottom.axhline(0.0, color="0.6", linewidth=0.8)
    bottom.set_ylabel("field frequency (Hz)")
    bottom.set_xlabel("sim time (s)")
    save(figure, path)
