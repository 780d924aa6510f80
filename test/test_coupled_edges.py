"""The coupled model in its two hard bands: just past a helix's step-out (a bottleneck whose
passage outlasts a window) and at the edges of a p:q locking band (a beat slower than a window).

test/data/coupled_edges*.json are written by bench/coupled_edges.py (``--issue-motor``: the
two-helix motor of issue 28, whose 1:2 band is known): seeded random motors, each
step-out and lock edge bisected on an independent RK4 integration, frequencies 1e-7 .. 1e-3
(relative) on both sides, each with a Birkhoff average over 100,000 time units.  Every case must
be within three of its estimates of that reference, or reported unconverged."""

import json

import numpy as np
import pytest

from tugwar_ros.io.motor_file import motor_from_mapping
from tugwar_ros.model import coupled_velocity, motor_coefficients

from conftest import REPO

FILES = sorted((REPO / "test" / "data").glob("coupled_edges*.json"))
MOTORS = [(path.name, row, json.loads(path.read_text())) for path in FILES
          for row in range(len(json.loads(path.read_text())["motors"]))]
REFERENCE_ERROR = 2e-6  # the references' own error: RK4 at 0.01, a Birkhoff average over 100,000 units


def dishonest(velocity, error, converged, reference):
    """Where a converged case's velocity is more than three estimates (and the reference's error) off."""
    return converged & np.isfinite(error) & (np.abs(velocity - reference) > 3.0 * error + REFERENCE_ERROR)


@pytest.mark.parametrize("name, row, data", MOTORS, ids=[f"{name}:{row}" for name, row, _ in MOTORS])
def test_edge_cases_are_within_three_estimates_or_unconverged(name, row, data):
    motor = motor_from_mapping(data["motors"][row], f"{name} motor {row}")
    cases = [case for case in data["cases"] if case["motor"] == row]
    if not cases:
        pytest.skip("no edge below 1.3x this motor's top step-out")
    frequencies = np.array([case["frequency"] for case in cases])
    reference = np.array([case["reference"] for case in cases])
    result = coupled_velocity(motor_coefficients([motor]), frequencies)
    bad = dishonest(result.velocity[0], result.error[0], result.converged[0], reference)
    assert not bad.any(), [(cases[k]["kind"], cases[k]["distance"], cases[k]["frequency"],
                            float(result.velocity[0, k]), float(result.error[0, k]), cases[k]["reference"])
                           for k in np.flatnonzero(bad)]


def test_the_family_covers_both_bands_at_every_distance():
    kinds = {(case["kind"], case["distance"]) for path in FILES for case in json.loads(path.read_text())["cases"]}
    for kind in ("step-out", "lock edge"):
        for distance in (1e-7, 1e-6, 1e-5, 1e-4, 1e-3):
            assert (kind, distance) in kinds and (kind, -distance) in kinds, (kind, distance)
