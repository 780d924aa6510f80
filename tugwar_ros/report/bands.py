"""Each motor's operating band as the selector computes it, from the lab and motor files a recording saved."""

from __future__ import annotations

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.report.recorded import lab_from_attachments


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
