"""Shared fixtures. DDS stays on loopback: every test gets its own ROS domain and a private Context."""

import itertools
import os
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)  # the ROS wheels install share/ under the venv
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MOTORS = REPO / "config" / "motors"


def pytest_sessionstart(session):
    """Compile the package once: in a fresh clone the editable install has no bytecode yet, and
    every command the tests start as a subprocess would compile it again, seconds on a busy
    machine, which tests that signal a running process must not mistake for start-up."""
    import compileall

    compileall.compile_dir(REPO / "tugwar_ros", quiet=1)

# Domain ids 1..101 are safe on Linux; start from this run's id and wrap, one per test.
_domains = itertools.cycle([(int(os.environ["ROS_DOMAIN_ID"]) + k) % 101 + 1 for k in range(101)])


@pytest.fixture
def domain_id():
    return next(_domains)


@pytest.fixture
def ros_context(domain_id):
    """An initialized private rclpy Context on a domain of its own, shut down afterwards."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    yield context
    context.try_shutdown()


def spin_until(executor, predicate, timeout: float) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` wall seconds pass; whether it held."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
        if predicate():
            return True
    return False


def wait_for(condition, timeout, interval=0.02):
    """Poll ``condition()`` every ``interval`` s for up to ``timeout`` wall seconds; its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(interval)
    return condition()


@contextmanager
def spinning(context, *nodes):
    """Spin the nodes in a background thread (the package's one spin loop); stop and join it on exit."""
    from tugwar_ros.nodes.runtime import spin

    stop = threading.Event()
    thread = threading.Thread(target=spin, args=(nodes,), kwargs=dict(until=stop.is_set, context=context),
                              daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=5)
        assert not thread.is_alive()


SHIPPED_CAMERA = dict(frame_rate=30.0, position_noise=0.2e-6, latency=0.05)  # bench_control's camera


def closed_loop(lab, settings, *, duration=300.0, seed=3):
    """The planner on ``lab``'s fleet (fabricated, thermal) seen through a 30 fps camera, in sim time."""
    from tugwar_ros.control import Planner
    from tugwar_ros.control.simulation import run_closed_loop
    from tugwar_ros.fleets import lab_fleet, lab_fleet_model
    from tugwar_ros.model.camera import Camera, CameraSpec

    planner = Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, settings)
    result = run_closed_loop(planner, lab_fleet(lab), Camera(CameraSpec(**SHIPPED_CAMERA), seed),
                             amplitude=lab.reference_field, duration=duration)
    return planner, result
