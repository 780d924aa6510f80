"""The identification sweep: fixed dwells, +F then -F (no net travel), that the learner fits once
they are over (``identify``: once per fleet)."""

from __future__ import annotations

import numpy as np

from tugwar_ros.control.settings import Settings
from tugwar_ros.control.tables import VelocityTable


class Sweep:
    """The dwells still to run, as (table column, end stamp s) pairs."""

    def __init__(self, table: VelocityTable, columns: np.ndarray, settings: Settings, start: float):
        """Dwells of ``identify_dwell`` from ``start`` at each of: every motor's fastest frequency
        (``identify_points`` 0), or ``identify_points`` frequencies evenly spread over the positive
        half of the LP's offered ``columns`` (a calibration of the fleet where its plans run)."""
        c = settings
        if c.identify_points:
            offered = columns[table.frequencies[columns] > 0]
            peaks = offered[np.unique(np.linspace(0, offered.size - 1, min(c.identify_points, offered.size))
                                      .round().astype(int))] if offered.size else offered
        else:
            positive = np.flatnonzero(table.frequencies > 0)
            peaks = np.unique(positive[np.argmax(np.abs(table.velocity[:, positive]), axis=1)])
        size = table.frequencies.size
        self.dwells, end = [], start
        for column in peaks:
            for index in (int(column), int(size - 1 - column)):
                end += c.identify_dwell
                self.dwells.append((index, end))
        frequencies = [float(table.frequencies[k]) for k, _ in self.dwells[::2]]
        where = (", ".join(f"{f:+.2f}" for f in frequencies) if len(frequencies) <= 12 else
                 f"{len(frequencies)} frequencies from {frequencies[0]:+.2f} to {frequencies[-1]:+.2f}")
        self.description = (f"identification sweep: {len(self.dwells)} dwells of {c.identify_dwell:g} s at "
                            f"{where} Hz and back ({len(self.dwells) * c.identify_dwell:g} s)")

    def column(self, now: float) -> int | None:
        """The table column to dwell at ``now``; None once the sweep is over."""
        while self.dwells and now >= self.dwells[0][1]:
            self.dwells.pop(0)
        return self.dwells[0][0] if self.dwells else None
