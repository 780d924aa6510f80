"""Benchmark of the live view: what a Foxglove client receives, against a plain subscriber.

A publisher *process* sends geometry_msgs/PoseArray (3 poses, the lab's swimmers/poses; its header
stamp is the wall time of publishing) at increasing rates for a few seconds each.  In this process
one executor spins both a plain rclpy subscription of the topic (the baseline: deserializes each
message) and the live view node (LiveViewNode: raw subscription, forwarded to the Foxglove
WebSocket server); a WebSocket client in a thread subscribes to the channel and deserializes every
binary message.  Printed per rate: messages sent, received by the baseline and by the client, and
the latency publish -> receipt (median and 99th percentile), with the ratios live / baseline.

Usage: ``python bench/bench_live_view.py [--quick]``; ROS domain ``BENCH_DOMAIN_ID`` (default 16).
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import threading
import time

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

import numpy as np  # noqa: E402

DOMAIN = int(os.environ.get("BENCH_DOMAIN_ID", "16"))
TOPIC = "/swimmers/poses"
MARK = f"bench_live_view_{os.getpid()}"  # frame_id of this run's messages: anything else on the topic is not counted

PUBLISHER_SCRIPT = r"""
import sys, time, rclpy
from geometry_msgs.msg import Pose, PoseArray
from rclpy.qos import QoSProfile
rate, seconds = float(sys.argv[1]), float(sys.argv[2])
context = rclpy.Context(); rclpy.init(context=context, domain_id=int(sys.argv[3]))
node = rclpy.create_node("bench_publisher", context=context)
publisher = node.create_publisher(PoseArray, sys.argv[4], QoSProfile(depth=1000))
deadline = time.monotonic() + 20
while publisher.get_subscription_count() < 2 and time.monotonic() < deadline:
    time.sleep(0.01)
time.sleep(float(sys.argv[5]))
message = PoseArray(poses=[Pose() for _ in range(3)])
message.header.frame_id = sys.argv[6]
total = int(rate * seconds)
start = time.monotonic()
sent = 0
while sent < total:
    due = min(total, int((time.monotonic() - start) * rate) + 1)
    while sent < due:
        now = time.time_ns()
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(now, 1_000_000_000)
        message.poses[0].position.z = float(sent)
        publisher.publish(message)
        sent += 1
    time.sleep(0.001)
print(sent, flush=True)
time.sleep(1.0)
context.try_shutdown()
"""


def stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def timed(latencies: list, message) -> None:
    if message.header.frame_id == MARK:
        latencies.append(time.time_ns() - stamp_ns(message))


def client(port: int, latencies: list, ready: threading.Event, stop: threading.Event) -> None:
    """A foxglove.sdk.v1 (= foxglove.websocket.v1) client: subscribe to TOPIC, time every message."""
    from geometry_msgs.msg import PoseArray
    from rclpy.serialization import deserialize_message
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None) as connection:
        subscribed = False
        while not stop.is_set():
            try:
                frame = connection.recv(timeout=0.1)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise" and not subscribed:
                    for channel in message["channels"]:
                        if channel["topic"] == TOPIC:
                            connection.send(json.dumps({"op": "subscribe",
                                                        "subscriptions": [{"id": 1, "channelId": channel["id"]}]}))
                            subscribed = True
                            ready.set()
            elif frame[0] == 0x01 and struct.unpack_from("<I", frame, 1)[0] == 1:
                timed(latencies, deserialize_message(frame[13:], PoseArray))


def trial(rate: float, seconds: float) -> dict:
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile

    from tugwar_ros.nodes.live_view import LiveViewNode
    from tugwar_ros.nodes.parameters import overrides
    from tugwar_ros.nodes.runtime import spin

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    baseline_node = rclpy.create_node("bench_baseline", context=context)
    baseline: list[int] = []
    baseline_node.create_subscription(PoseArray, TOPIC, lambda m: timed(baseline, m),
                                      QoSProfile(depth=1000))
    live = LiveViewNode(context=context, parameter_overrides=overrides({"port": 0, "discovery_period": 0.1}))
    stop, spin_stop, ready = threading.Event(), threading.Event(), threading.Event()
    forwarded: list[int] = []
    spinner = threading.Thread(target=spin, args=([baseline_node, live],), kwargs=dict(until=spin_stop.is_set),
                               daemon=True)
    spinner.start()
    publisher = subprocess.Popen([sys.executable, "-c", PUBLISHER_SCRIPT, str(rate), str(seconds), str(DOMAIN),
                                  TOPIC, "1.5", MARK], stdout=subprocess.PIPE, text=True)
    reader = None
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and reader is None:
        if TOPIC in live.topics:
            reader = threading.Thread(target=client, args=(live.server.port, forwarded, ready, stop), daemon=True)
            reader.start()
        time.sleep(0.02)
    ready.wait(20)
    out, _ = publisher.communicate(timeout=seconds + 60)
    time.sleep(1.0)  # the last messages drain
    stop.set()
    reader.join(timeout=10)
    spin_stop.set()
    spinner.join(timeout=10)
    live.destroy_node()
    baseline_node.destroy_node()
    context.try_shutdown()
    return {"sent": int(out.strip() or 0), "baseline": np.asarray(baseline) * 1e-6,
            "live": np.asarray(forwarded) * 1e-6}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter trials")
    args = parser.parse_args()
    seconds = 1.5 if args.quick else 3.0
    print(f"live view: PoseArray (3 poses) from a publisher process, {seconds:g} s per rate; "
          "baseline: a plain rclpy subscriber in the same executor")
    print(f"{'rate/s':>8} {'sent':>7} {'baseline':>9} {'live':>7} {'live/baseline':>14} "
          f"{'median ms base':>15} {'live':>7} {'p99 ms base':>12} {'live':>7}")
    for rate in (50.0, 500.0, 2000.0, 5000.0):
        result = trial(rate, seconds)
        base, live = result["baseline"], result["live"]
        med = (np.median(base), np.median(live)) if len(base) and len(live) else (np.nan, np.nan)
        p99 = (np.percentile(base, 99), np.percentile(live, 99)) if len(base) and len(live) else (np.nan, np.nan)
        print(f"{rate:8.0f} {result['sent']:7d} {len(base):9d} {len(live):7d} {len(live) / max(len(base), 1):14.3f} "
              f"{med[0]:15.3f} {med[1]:7.3f} {p99[0]:12.3f} {p99[1]:7.3f}")


if __name__ == "__main__":
    main()
