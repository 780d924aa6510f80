"""What the selector said on ``selector/status``, as recorded: its last word and its decisions."""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field

import numpy as np

from tugwar_ros.stamps import header_seconds

MAX_STATUS_TEXT = 500  # characters of one recorded status value kept (a failure's reason fits)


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
