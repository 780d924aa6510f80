"""Benchmark of the recording side: throughput, size, replay timing; each against a baseline.

1. ``tugwar record`` as shipped (its own process, its default queue depth, compression, chunking
   and fsync), 20 s per trial at 5,000 and 20,000 msg/s: a publisher *process* sends numbered
   std_msgs/Float64 messages (16 bytes serialized) over DDS (LOCALHOST, reliable); the file is
   read back and every number checked.  Baseline: a plain raw subscription with the same queue
   depth that only keeps the numbers (one executor, one core), same rates, same run.  Printed per
   trial: what was offered, what arrived, the loss and its longest gap; then per rate the ratio of
   the fractions delivered (recorder / baseline).
2. Bytes per recorded lab-second for a synthetic lab-like message mix at the lab's rates (field/*
   200 Hz, swimmers/* 50 Hz, markers and status 10 Hz, /clock 100 Hz, 3 motors), written through
   the recorder's writer (zstd, lz4, none).  Baseline: the raw serialized bytes of the same messages.
   2b. The same for a short run of the real lab nodes (``tugwar lab``'s list, sim time x20),
   recorded live by the recorder in sim time.
3. Replay timing error: a 3 s lab-like recording replayed into a subscriber; |arrival - schedule|
   median and 99th percentile.  Baseline: the same messages published from memory by a plain
   sleep-until loop in the same process.

Usage: ``python bench/bench_recording.py [--quick] [--throughput-only]`` (about 3 minutes; the
throughput trials alone 1.5).  Uses its own ROS domain id (``BENCH_DOMAIN_ID``, default 87).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

import numpy as np  # noqa: E402

from tugwar_ros.cli.record import DEFAULT_QUEUE_DEPTH as QUEUE_DEPTH  # noqa: E402 - what `tugwar record` uses

DOMAIN = int(os.environ.get("BENCH_DOMAIN_ID", "87"))
TOPIC = "/bench/data"

PUBLISHER_SCRIPT = r"""
import sys, time, rclpy
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64
rate, seconds = float(sys.argv[1]), float(sys.argv[2])
total = int(rate * seconds)
payloads = [serialize_message(Float64(data=float(i))) for i in range(total)]  # every message its own number
context = rclpy.Context(); rclpy.init(context=context, domain_id=int(sys.argv[3]))
node = rclpy.create_node("bench_publisher", context=context)
publisher = node.create_publisher(Float64, sys.argv[4], QoSProfile(depth=20000))
deadline = time.monotonic() + 60
while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
    time.sleep(0.01)
time.sleep(0.5)
start = time.monotonic()
sent = 0
while sent < total and time.monotonic() - start < seconds:  # a slow machine offers less, never longer
    due = int((time.monotonic() - start) * rate) + 1
    while sent < min(due, total):
        publisher.publish(payloads[sent])
        sent += 1
    time.sleep(0.0005)
elapsed = time.monotonic() - start
print(sent, elapsed, flush=True)
time.sleep(1.0)
context.try_shutdown()
"""


def _spin_until(executor, condition, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not condition():
        executor.spin_once(timeout_sec=0.05)
    return condition()


def _losses(numbers, sent: int) -> tuple[int, int]:
    """(messages missing, longest run of consecutive missing ones) among 0..sent-1."""
    seen = np.zeros(sent, dtype=bool)
    numbers = np.asarray(numbers, dtype=np.int64)
    seen[numbers[(numbers >= 0) & (numbers < sent)]] = True
    missing = ~seen
    if not missing.any():
        return 0, 0
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    return int(missing.sum()), int(runs.max())


def _publisher(rate: float, seconds: float):
    environment = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN))
    return subprocess.Popen([sys.executable, "-c", PUBLISHER_SCRIPT, str(rate), str(seconds), str(DOMAIN), TOPIC],
                            stdout=subprocess.PIPE, text=True, env=environment)


def cli_trial(rate: float, seconds: float, directory: Path, queue_depth: int | None = None) -> dict:
    """``tugwar record`` as shipped (its defaults, or ``--queue-depth``), a publisher process at ``rate``."""
    import signal
    import struct

    from tugwar_ros.recording.reader import iter_messages

    path = directory / f"cli_{int(rate)}_{queue_depth or 'default'}.mcap"
    command = [os.path.join(os.path.dirname(sys.executable), "tugwar"), "record", "-o", str(path), "--topics", TOPIC]
    if queue_depth:
        command += ["--queue-depth", str(queue_depth)]
    environment = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN))
    recorder = subprocess.Popen(command, env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    publisher = _publisher(rate, seconds)
    output, _ = publisher.communicate(timeout=seconds + 120)
    time.sleep(1.0)  # the recorder takes what is still queued
    recorder.send_signal(signal.SIGINT)
    recorder.wait(timeout=60)
    sent, publish_seconds = output.split()
    numbers = [struct.unpack_from("<d", message.data, 4)[0] for message in iter_messages(path)]
    missing, gap = _losses(numbers, int(sent))
    return {"sent": int(sent), "publish_seconds": float(publish_seconds), "received": len(numbers),
            "missing": missing, "gap": gap, "file_bytes": path.stat().st_size}


def baseline_trial(rate: float, seconds: float) -> dict:
    """A plain raw subscription that only keeps each message's number (one executor, one core)."""
    import struct

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    executor = SingleThreadedExecutor(context=context)
    node = rclpy.create_node("bench_baseline", context=context)
    numbers = []
    node.create_subscription(Float64, TOPIC, lambda data, info: numbers.append(struct.unpack_from("<d", data, 4)[0]),
                             QoSProfile(depth=QUEUE_DEPTH), raw=True)  # the depth `tugwar record` uses by default
    executor.add_node(node)
    publisher = _publisher(rate, seconds)
    while publisher.poll() is None:
        executor.spin_once(timeout_sec=0.05)
    output, _ = publisher.communicate(timeout=30)
    _spin_until(executor, lambda: False, 1.0)
    node.destroy_node()
    executor.shutdown()
    context.try_shutdown()
    sent, publish_seconds = output.split()
    missing, gap = _losses(numbers, int(sent))
    return {"sent": int(sent), "publish_seconds": float(publish_seconds), "received": len(numbers),
            "missing": missing, "gap": gap, "file_bytes": 0}


def bench_throughput(rates, seconds, directory) -> None:
    print(f"1. `tugwar record` as shipped (defaults: queue depth {QUEUE_DEPTH}, zstd, 0.5 s chunks, fsync), "
          f"{seconds:.0f} s per "
          "trial; Float64 messages (16 bytes) from a publisher process, reliable")
    print(f"   {'target/s':>8} {'kind':>14} {'sent':>7} {'offered/s':>9} {'received':>8} {'lost':>6} {'lost %':>7} "
          f"{'max gap':>7}")
    results = {}
    for rate in rates:
        for kind in ("baseline", "tugwar record"):
            trial = baseline_trial(rate, seconds) if kind == "baseline" else cli_trial(rate, seconds, directory)
            results[rate, kind] = trial
            offered = trial["sent"] / trial["publish_seconds"]
            print(f"   {rate:8.0f} {kind:>14} {trial['sent']:7d} {offered:9.0f} {trial['received']:8d} "
                  f"{trial['missing']:6d} {100 * trial['missing'] / max(trial['sent'], 1):6.3f}% {trial['gap']:7d}",
                  flush=True)
    for rate in rates:
        base, ours = results[rate, "baseline"], results[rate, "tugwar record"]
        ratio = (ours["received"] / ours["sent"]) / max(base["received"] / base["sent"], 1e-9)
        offered = {kind: results[rate, kind]["sent"] / results[rate, kind]["publish_seconds"] for kind in
                   ("baseline", "tugwar record")}
        # a publisher that could not keep the target rate offered its subscriber another load
        unequal = abs(offered["baseline"] - offered["tugwar record"]) > 0.05 * rate
        print(f"   {rate:.0f}/s: delivered fraction tugwar record / baseline = {ratio:.4f}"
              + (f" (not at equal load: offered {offered['tugwar record']:.0f}/s to tugwar record, "
                 f"{offered['baseline']:.0f}/s to the baseline)" if unequal else ""))


def lab_mix(seconds: float):
    """(topic, type, log time ns, serialized bytes) of a lab-like run, in time order."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, PoseStamped, Vector3
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, MagneticField
    from std_msgs.msg import ColorRGBA, Float64
    from visualization_msgs.msg import Marker, MarkerArray

    motors = ("low", "mid", "high")
    rng = np.random.default_rng(1)
    events = []

    def add(rate, topic, type_name, make):
        for k in range(int(seconds * rate)):
            t = k / rate
            events.append((t, topic, type_name, make(t, k)))

    def stamp(t):
        return Time(sec=int(t), nanosec=int((t % 1) * 1e9))

    def joint_state(t, k):
        m = JointState(name=["field"], position=[math.fmod(2 * math.pi * 3.0 * t, 2 * math.pi)], velocity=[2 * math.pi * 3.0],
                       effort=[0.005])
        m.header.stamp, m.header.frame_id = stamp(t), "lab"
        return m

    def vector(t, k):
        m = MagneticField(magnetic_field=Vector3(x=0.005 * math.cos(6 * math.pi * t), y=0.005 * math.sin(6 * math.pi * t)))
        m.header.stamp, m.header.frame_id = stamp(t), "lab"
        return m

    def position(index, t):
        return Point(x=(index - 1) * 2e-5, y=rng.normal(0, 1e-8), z=1e-6 * t * (index + 1) + rng.normal(0, 1e-8))

    def poses(t, k):
        m = PoseArray(poses=[Pose(position=position(i, t)) for i in range(3)])
        m.header.stamp, m.header.frame_id = stamp(t), "lab"
        return m

    def markers(t, k):
        array = MarkerArray()
        for i, name in enumerate(motors):
            for helix in range(3):
                marker = Marker(ns=name, id=helix, type=Marker.LINE_STRIP, action=Marker.ADD, color=ColorRGBA(r=1.0, a=1.0))
                marker.header.stamp, marker.header.frame_id = stamp(t), "lab"
                marker.scale.x = 1e-7
                marker.points = [Point(x=(i - 1) * 2e-5 + 2e-6 * math.cos(a / 3 + 5 * t), y=2e-6 * math.sin(a / 3 + 5 * t),
                                       z=1e-6 * t + a * 1e-7) for a in range(40)]
                array.markers.append(marker)
        return array

    def status(t, k):
        values = [KeyValue(key=f"{name}.distance_m", value=f"{1e-5 * (1 - t / seconds):.6e}") for name in motors]
        values += [KeyValue(key="mode", value="moving"), KeyValue(key="selected", value="mid"),
                   KeyValue(key="frequency_hz", value=f"{3.0 + 0.01 * k:.4f}")]
        return DiagnosticArray(status=[DiagnosticStatus(name="selector", message="moving mid", values=values)])

    add(200, "/field/state", "sensor_msgs/msg/JointState", joint_state)
    add(200, "/field/frequency", "std_msgs/msg/Float64", lambda t, k: Float64(data=3.0 + 0.001 * k))
    add(200, "/field/vector", "sensor_msgs/msg/MagneticField", vector)
    add(10, "/field/frequency_command", "std_msgs/msg/Float64", lambda t, k: Float64(data=3.0))
    add(50, "/swimmers/poses", "geometry_msgs/msg/PoseArray", poses)
    for i, name in enumerate(motors):
        def pose(t, k, i=i):
            m = PoseStamped(pose=Pose(position=position(i, t)))
            m.header.stamp, m.header.frame_id = stamp(t), "lab"
            return m

        def helices(t, k, i=i):
            m = JointState(name=["h0", "h1", "h2"], position=[math.fmod(5.0 * t * (j + 1), 6.28) for j in range(3)],
                           velocity=[5.0 * (j + 1) for j in range(3)])
            m.header.stamp = stamp(t)
            return m

        add(50, f"/swimmers/{name}/pose", "geometry_msgs/msg/PoseStamped", pose)
        add(50, f"/swimmers/{name}/helices", "sensor_msgs/msg/JointState", helices)
        add(1, f"/swimmers/{name}/goal", "geometry_msgs/msg/PointStamped", lambda t, k: PointStamped(point=Point(z=3e-5)))
    add(10, "/swimmers/markers", "visualization_msgs/msg/MarkerArray", markers)
    add(10, "/selector/status", "diagnostic_msgs/msg/DiagnosticArray", status)
    add(100, "/clock", "rosgraph_msgs/msg/Clock", lambda t, k: Clock(clock=stamp(t)))
    events.sort(key=lambda event: event[0])
    start = 1_700_000_000_000_000_000
    return [(topic, type_name, start + int(t * 1e9), serialize_message(message)) for t, topic, type_name, message in events]


def write_mix(path, mix, compression="zstd"):
    from rclpy.qos import QoSProfile

    from tugwar_ros.recording import qos as mcap_qos
    from tugwar_ros.recording import schema as mcap_schema
    from tugwar_ros.recording.writer import McapRecordingWriter

    writer = McapRecordingWriter(path, compression=compression, fsync=False)
    channels = {}
    for topic, type_name, log_time, data in mix:
        if topic not in channels:
            schema = writer.add_schema(type_name, "ros2msg", mcap_schema.message_definition(type_name).encode())
            channels[topic] = writer.add_channel(topic, "cdr", schema, {
                "offered_qos_profiles": mcap_qos.profiles_yaml([QoSProfile(depth=10)]),
                "topic_type_hash": mcap_schema.type_hash(type_name)})
        writer.add_message(channels[topic], log_time, log_time, data)
    writer.close()


def bench_size(seconds, directory) -> None:
    mix = lab_mix(seconds)
    raw = sum(len(data) for *_, data in mix)
    print(f"2. bytes per recorded lab-second (synthetic lab mix: {len(mix) / seconds:.0f} msg/s, 3 motors, {seconds:.0f} s)")
    print(f"   baseline (raw serialized bytes): {raw / seconds:10.0f} B/s")
    for compression in ("zstd", "lz4", "none"):
        path = directory / f"lab_{compression}.mcap"
        started = time.perf_counter()
        write_mix(path, mix, compression)
        took = time.perf_counter() - started
        size = path.stat().st_size
        print(f"   {compression:>5}: {size / seconds:10.0f} B/s  ratio to baseline {size / raw:5.3f}  "
              f"(written at {len(mix) / took:,.0f} msg/s by the writer alone)")


def bench_real_lab(wall_seconds, directory) -> None:
    """The real lab nodes (``tugwar lab``'s session, sim time x20) recorded for ``wall_seconds``."""
    from tugwar_ros.recording import reader as mcap_reader

    try:
        from tugwar_ros.io.lab_file import load_lab
        from tugwar_ros.nodes.composition import LabSession
    except ImportError as error:
        print(f"2b. real lab run: skipped ({error})")
        return
    lab = load_lab(None)
    path = directory / "real_lab.mcap"
    with LabSession(lab, time_scale=20.0, record=path, domain_id=DOMAIN) as session:
        session.spin(timeout=wall_seconds)
    summary = mcap_reader.read_summary(path)
    raw = sum(len(message.data) for message in mcap_reader.iter_messages(path))
    seconds = max(summary.duration_seconds, 1e-9)
    print(f"2b. real lab run (tugwar lab's nodes, x20 sim time, {wall_seconds:.0f} s wall = {seconds:.0f} lab-s, "
          f"{summary.message_count} messages on {len(summary.topics)} topics)")
    print(f"   baseline (raw serialized bytes): {raw / seconds:10.0f} B/lab-s")
    print(f"   recorded file (zstd, with schemas, indexes, lab and motor files): {summary.size_bytes / seconds:10.0f} B/lab-s"
          f"  ratio {summary.size_bytes / max(raw, 1):5.3f}")


def bench_replay(seconds, directory) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile

    from tugwar_ros.nodes.replay import ReplayNode
    from tugwar_ros.recording import schema as mcap_schema

    mix = [event for event in lab_mix(seconds) if event[0] in ("/field/state", "/field/frequency", "/swimmers/poses",
                                                               "/swimmers/markers")]
    path = directory / "replay.mcap"
    write_mix(path, mix)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    listener = rclpy.create_node("bench_listener", context=context)
    arrivals = []
    topics = sorted({topic for topic, *_ in mix})
    types = {topic: type_name for topic, type_name, *_ in mix}
    for topic in topics:
        listener.create_subscription(
            mcap_schema.message_class(types[topic]),
            topic,
            lambda data, info: arrivals.append(time.monotonic()),
            QoSProfile(depth=5000),
            raw=True,
        )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    schedule = (np.array([log for _, _, log, _ in mix]) - mix[0][2]) / 1e9

    def errors():
        times = np.array(arrivals[: len(schedule)])
        return np.abs((times - times[0]) - schedule[: len(times)])

    # baseline: the same messages from memory, sleep-until loop
    baseline_node = rclpy.create_node("bench_baseline_player", context=context)
    publishers = {topic: baseline_node.create_publisher(mcap_schema.message_class(types[topic]), topic, QoSProfile(depth=1000))
                  for topic in topics}
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in publishers.values()):
        time.sleep(0.01)
    start = time.monotonic()
    for (topic, _, _, data), offset in zip(mix, schedule):
        remaining = start + offset - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)
        publishers[topic].publish(data)
    time.sleep(0.5)
    baseline = errors()
    received_baseline = len(arrivals)
    baseline_node.destroy_node()
    arrivals.clear()
    time.sleep(0.3)
    replay = ReplayNode(path, context=context)
    replay.wait_for_subscribers(10)
    replay.play()
    time.sleep(0.5)
    replayed = errors()
    received_replay = len(arrivals)
    stop.set()
    thread.join(5)
    replay.destroy_node()
    listener.destroy_node()
    context.try_shutdown()
    print(f"3. replay timing error, {len(mix)} messages over {seconds:.0f} s (|arrival - recorded schedule|)")
    for name, values, received in (("baseline", baseline, received_baseline), ("replay", replayed, received_replay)):
        print(f"   {name:>8}: received {received}/{len(mix)}  median {np.median(values) * 1e3:6.3f} ms  "
              f"p99 {np.percentile(values, 99) * 1e3:6.3f} ms")
    print(f"   ratio replay/baseline: median {np.median(replayed) / max(np.median(baseline), 1e-9):.2f}, "
          f"p99 {np.percentile(replayed, 99) / max(np.percentile(baseline, 99), 1e-9):.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter trials (5 s instead of 20 s)")
    parser.add_argument("--throughput-only", action="store_true", help="only section 1")
    args = parser.parse_args(argv)
    rates = (5000, 20000)
    with tempfile.TemporaryDirectory(prefix="tugwar_bench_") as directory:
        directory = Path(directory)
        bench_throughput(rates, 5.0 if args.quick else 20.0, directory)
        if args.throughput_only:
            return 0
        bench_size(10.0 if args.quick else 30.0, directory)
        bench_real_lab(3.0 if args.quick else 6.0, directory)
        bench_replay(3.0, directory)
    return 0


if __name__ == "__main__":
    sys.exit(main())
