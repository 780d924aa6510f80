"""The one way this package spins ROS nodes: :func:`spin`, the :class:`Runtime` around it, and
:func:`run_node`, every node executable's ``main``.

A :class:`Runtime` is one process's ROS: a context initialised with no rclpy signal handler, and
:class:`~tugwar_ros.signals.StopSignals` caught from before ``rclpy.init`` until the process exits.
The first SIGINT, SIGTERM or SIGHUP ends :func:`spin` at its next check (within ``SPIN_PERIOD``);
then the caller finishes its work (a recording's last messages and summary) and the runtime
destroys its nodes and shuts its context down, with every further signal ignored: ``ros2 launch``
forwards a second SIGINT, which must not interrupt ``destroy_node`` or a recording's summary.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable
from enum import Enum

from tugwar_ros.errors import TugwarInputError

SPIN_PERIOD = 0.05  # s: how long one spin_once waits for work, so how soon a stop or a condition is seen


class SpinEnd(Enum):
    """Why :func:`spin` returned."""

    CONDITION = "condition"  # ``until()`` held
    SIGNAL = "signal"  # a stop signal came
    TIMEOUT = "timeout"  # ``timeout`` wall seconds passed
    SHUTDOWN = "shutdown"  # the context was shut down from outside


def spin(nodes: Iterable, *, until: Callable[[], bool] | None = None, stop=None, timeout: float | None = None,
         context=None) -> SpinEnd:
    """Spin ``nodes`` in one executor until ``until()`` holds, ``stop`` (a StopSignals) has received
    a signal, ``timeout`` wall seconds pass, or the context is shut down; say which.

    ``context`` defaults to the first node's.  The executor is shut down on return (its nodes stay).
    """
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    nodes = list(nodes)
    context = context if context is not None else nodes[0].context
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        while True:
            if stop is not None and stop.received:
                return SpinEnd.SIGNAL
            if until is not None and until():
                return SpinEnd.CONDITION
            if not context.ok():
                return SpinEnd.SHUTDOWN
            if deadline is not None and time.monotonic() >= deadline:
                return SpinEnd.TIMEOUT
            executor.spin_once(timeout_sec=SPIN_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        return SpinEnd.SHUTDOWN
    except RuntimeError:
        # a shutdown from outside under a running executor can fail inside a message take
        # ("Unable to convert call argument ..."): that is shutdown, not an error
        if context.ok():
            raise
        return SpinEnd.SHUTDOWN
    finally:
        executor.shutdown(timeout_sec=1.0)


class Runtime:
    """``with Runtime(domain_id=...) as runtime: runtime.add(node); runtime.spin(until=...)``.

    Without ``context`` it creates one and initialises it (with ``args``, e.g. ``--ros-args ...``,
    and ``domain_id``), and shuts it down on exit; a given context is used as it is and left
    running.  On exit, however the block ends, stop signals are ignored from then on, every added
    node is destroyed (in the order added) and the context shut down.
    """

    def __init__(self, *, args=None, domain_id: int | None = None, context=None):
        self._args, self._domain_id = args, domain_id
        self._own_context = context is None
        self.context = context
        self.nodes: list = []
        self.stop = None

    def __enter__(self) -> Runtime:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from tugwar_ros.signals import StopSignals

        # the handlers first: a signal while rclpy starts (or a node builds) stops the run too
        self.stop = StopSignals().__enter__()
        try:
            if self._own_context:
                self.context = rclpy.Context()
                rclpy.init(args=self._args, context=self.context, domain_id=self._domain_id,
                           signal_handler_options=SignalHandlerOptions.NO)
        except BaseException:
            self.stop.__exit__(None, None, None)
            raise
        return self

    def add(self, node):
        """Spin ``node`` with the others, and destroy it on exit; returns it."""
        self.nodes.append(node)
        return node

    def spin(self, *, until: Callable[[], bool] | None = None, timeout: float | None = None) -> SpinEnd:
        """:func:`spin` of every added node, stopped by a stop signal too."""
        return spin(self.nodes, until=until, stop=self.stop, timeout=timeout, context=self.context)

    def ignore_signals(self) -> None:
        """From now on every stop signal is ignored (the run is finishing)."""
        self.stop.teardown()

    @property
    def stopped(self) -> bool:
        """Whether a stop signal came."""
        return self.stop.received

    def __exit__(self, *exc) -> None:
        self.stop.teardown()
        try:
            for node in self.nodes:
                node.destroy_node()
            self.nodes = []
        finally:
            if self._own_context:
                self.context.try_shutdown()
            self.stop.__exit__(None, None, None)


def run_node(node_class: Callable, program: str, args=None) -> int:
    """A node executable's ``main``: ``node_class(context=...)`` spun until a stop signal or an
    external shutdown; 0 then, 2 with one line ``program: error: ...`` for bad input at start-up
    (a parameter, the lab file).  Late signals are ignored until the process has exited."""
    from tugwar_ros.signals import ignore_stop_signals

    status = 0
    try:
        with Runtime(args=args) as runtime:
            runtime.add(node_class(context=runtime.context))
            runtime.spin()
    except TugwarInputError as error:
        print(f"{program}: error: {without_prefix(str(error), program)}", file=sys.stderr)
        status = 2
    finally:
        ignore_stop_signals()  # the process exits now: a late signal must not turn a clean exit into -2
    return status


def without_prefix(message: str, program: str) -> str:
    """``message`` without a leading ``program: `` (a node names itself in its errors)."""
    return message[len(program) + 2:] if message.startswith(f"{program}: ") else message
