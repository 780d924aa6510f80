"""The lab's composition: its nodes in one process, and an observer of what the run did.

:func:`build_lab_nodes` is the one list of the lab's nodes (field generator, swimmer simulator,
selector, plus hooks such as a recorder); :func:`make_observer` records poses (measured
``swimmers/poses``, and the truth on ``swimmers/true_poses`` when the simulator publishes it), the
field frequency and the selector's status.  ``tugwar lab``, the tests and the benchmarks share them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

NODE_NAMES = ("field_generator", "swimmer_simulator", "selector")


@dataclass
class Recording:
    """What the observer saw, in sim time."""

    time: list = field(default_factory=list)  # stamps of swimmers/poses, s
    positions: list = field(default_factory=list)  # (M, 3) m per sample, measured
    true_time: list = field(default_factory=list)  # stamps of swimmers/true_poses, s
    true_positions: list = field(default_factory=list)  # (M, 3) m per sample, the truth
    frequency_time: list = field(default_factory=list)
    frequency: list = field(default_factory=list)
    selected: list = field(default_factory=list)  # names selected ('' if none) per pose sample
    true_selected: list = field(default_factory=list)
    mode: str = "waiting"
    failure: str = ""
    failed_motors: list = field(default_factory=list)
    reached_time: dict = field(default_factory=dict)
    foreign_poses: int = 0  # pose arrays whose shape did not match the fleet (another process)

    @property
    def has_truth(self) -> bool:
        return bool(self.true_positions)


def make_observer(context, recording: Recording, names: list[str]):
    """A node that records swimmers/poses, swimmers/true_poses, field/frequency and selector/status."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseArray
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from tugwar_ros.stamps import header_seconds

    # hidden (a leading '_'): not a lab node, so the recorder does not save its parameters as one
    node = Node("_lab_observer", context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])
    state = {"selected": ""}

    def poses_into(times, positions, selected):
        def on_poses(message):
            if len(message.poses) != len(names):
                recording.foreign_poses += 1
                return
            points = [(p.position.x, p.position.y, p.position.z) for p in message.poses]
            if not np.all(np.isfinite(points)):
                recording.foreign_poses += 1
                return
            times.append(header_seconds(message.header))
            positions.append(points)
            selected.append(state["selected"].split(",") if recording.mode == "moving" else [])
        return on_poses

    def on_frequency(message):
        recording.frequency_time.append(node.get_clock().now().nanoseconds * 1e-9)
        recording.frequency.append(message.data)

    def on_status(message):
        for status in message.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == "selector":
                recording.mode = values.get("mode", "")
                state["selected"] = values.get("selected", "")
                recording.failure = values.get("failure", "")
                recording.failed_motors = [n for n in values.get("failed_motors", "").split(",") if n]
            elif status.name.startswith("selector/"):
                try:
                    recording.reached_time[status.name.split("/", 1)[1]] = float(values.get("reached_time_s", "nan"))
                except ValueError:
                    pass

    node.create_subscription(PoseArray, "swimmers/poses",
                             poses_into(recording.time, recording.positions, recording.selected), 50)
    node.create_subscription(PoseArray, "swimmers/true_poses",
                             poses_into(recording.true_time, recording.true_positions, recording.true_selected), 50)
    node.create_subscription(Float64, "field/frequency", on_frequency, 50)
    node.create_subscription(DiagnosticArray, "selector/status", on_status, 50)
    return node


def node_parameters(node_name: str, params_dir: Path, extra: dict, specs=None) -> list:
    """The node's parameters from ``params_dir/<node>_params.yaml`` (names it does not declare, in
    ``specs``, refused), then ``extra`` over them."""
    from tugwar_ros.nodes.parameters import overrides, parameters_from_file

    path = params_dir / f"{node_name}_params.yaml"
    declared = None if specs is None else [spec.name for spec in specs]
    loaded = parameters_from_file(path, node_name, declared) if path.is_file() else []
    extra_names = set(extra)
    return [p for p in loaded if p.name not in extra_names] + overrides(extra)


def build_lab_nodes(context, lab, *, time_scale: float = 10.0, params_dir: Path | None = None,
                    selector_overrides: dict | None = None, extra_nodes=()) -> list:
    """The lab's nodes, in sim time, sharing ``context`` and the parsed ``lab``.

    ``extra_nodes`` are callables ``factory(context, sim_parameters) -> Node`` appended after the
    three (the hook for a recorder: ``sim_parameters`` is ``{"use_sim_time": True}``).
    """
    from tugwar_ros.io.paths import config_directory
    from tugwar_ros.nodes import field_generator, selector, swimmer_simulator

    params_dir = Path(params_dir) if params_dir else config_directory()
    sim = {"use_sim_time": True}
    axis = [float(v) for v in lab.rotation_axis]
    lab_file = str(lab.path)
    # every params file read and checked before any node starts: a bad one is one line, no node's log
    field = node_parameters("field_generator", params_dir,
                            {**sim, "rotation_axis": axis, "amplitude": lab.reference_field}, field_generator.SPECS)
    simulator = node_parameters("swimmer_simulator", params_dir,
                                {**sim, "time_scale": float(time_scale), "lab_file": lab_file,
                                 "clock_rate": lab_clock_rate(time_scale)}, swimmer_simulator.SPECS)
    control = node_parameters("selector", params_dir, {**sim, "lab_file": lab_file, **(selector_overrides or {})},
                              selector.SPECS)
    return [
        field_generator.FieldGenerator(context=context, parameter_overrides=field),
        swimmer_simulator.SwimmerSimulator(lab=lab, context=context, parameter_overrides=simulator),
        selector.Selector(lab=lab, context=context, parameter_overrides=control),
    ] + [factory(context, dict(sim)) for factory in extra_nodes]


def lab_clock_rate(time_scale: float) -> float:
    """/clock ticks per wall second for ``time_scale``: 50 per sim second, within 100-1000 per wall second.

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
