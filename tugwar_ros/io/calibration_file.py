"""Calibration files: what a run measured of its fleet, for the next run of the same fleet (JSON).

A calibration holds the measured segments of :class:`~tugwar_ros.control.calibration.Measurements`
(field amplitude T, frequency Hz, duration s, each motor's displacement m), whether an
identification sweep ran to its end among them, each motor's name with a digest of its design
(a calibration of another fleet, or of motors since redesigned, is refused), and, to read, what
the learner made of them; from a simulated lab also its ``fabrication`` (seed and each motor's
fabrication error: the simulator's motors are these draws, and another draw is other motors).  The
measurements are SI and model-free: the next run's learner, of
either form, fits them again.  JSON, not YAML, because it is written by the selector and holds
up to 1500 segments a motor; read with the caps of :mod:`tugwar_ros.io.schema` (a regular file of
at most ``MAX_CALIBRATION_BYTES``, every count and number checked before anything is built)::

    {"format": "tugwar_ros calibration", "version": 1, "created": "2026-12-14T02:00:00Z",
     "identified": true,
     "motors": [{"name": "e1", "design": "3f0c..."}, ...],
     "fabrication": {"seed": 7, "fabrication_error": {"e1": 0.02, ...}},
     "segments": {"field_amplitude": [...], "frequency": [...], "duration": [...],
                  "displacement": [[dz_1, ..., dz_M], ...]},
     "learned": {"form": "mean-field", "motors": {"e1": {"step_out_scales": [...], "propulsion": [...],
                 "summary": "..."}}}}
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from tugwar_ros.control.calibration import Measurements
from tugwar_ros.control.learning import MAX_SEGMENTS
from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.lab_file import MAX_DISTANCE, MAX_FLEET
from tugwar_ros.io.motor_file import motor_to_mapping
from tugwar_ros.io.schema import check_keys, checked_path, output_file_problem, read_regular_file, replaced_file_mode
from tugwar_ros.model.fleet import MAX_FIELD_AMPLITUDE, MAX_FIELD_FREQUENCY
from tugwar_ros.model.montecarlo import FABRICATION_ERROR, SEED
from tugwar_ros.validation import Choice, Range, is_integer

FORMAT = "tugwar_ros calibration"
VERSION = 1
MAX_CALIBRATION_BYTES = 32 << 20  # 32 MiB: eight motors' 1500 segments are ~0.4 MB
MAX_CELLS = 1_000_000  # segments x motors in one file (~25 MB of JSON: within MAX_CALIBRATION_BYTES)
MAX_DURATION = 3600.0  # s: one segment (the planner's are ~1 s)
# what a segment may hold (the field is on during a segment: B > 0)
SEGMENT_LIMITS = {"field_amplitude": Range(0.0, MAX_FIELD_AMPLITUDE, low_open=True, unit="T"),
                  "frequency": Range(-MAX_FIELD_FREQUENCY, MAX_FIELD_FREQUENCY, unit="Hz"),  # what the field makes
                  "duration": Range(0.0, MAX_DURATION, low_open=True, unit="s"),
                  "displacement": Range(-2 * MAX_DISTANCE, 2 * MAX_DISTANCE, unit="m")}  # from one goal to another
IDENTIFIED = Choice((True, False), "true or false")
KEYS = ("format", "version", "created", "identified", "motors", "fabrication", "segments", "learned")
SEGMENT_KEYS = ("field_amplitude", "frequency", "duration", "displacement")


def design_digest(motor) -> str:
    """16 hex digits of SHA-256 over the motor's design (its motor file's content, canonical JSON)."""
    text = json.dumps(motor_to_mapping(motor), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def calibration_document(fleet, measurements: Measurements, learner=None, fabrication: dict | None = None) -> dict:
    """The calibration of ``fleet`` (:class:`~tugwar_ros.control.FleetModel`) as a JSON-ready mapping;
    ``fabrication``: a simulated lab's (:func:`~tugwar_ros.io.lab_file.lab_fabrication`).  A fleet
    so large that its segments would pass MAX_CELLS keeps the newest that fit (what the reader takes)."""
    count = measurements.count
    keep = slice(count - min(count, MAX_CELLS // max(1, len(fleet.names))), count)
    document = {
        "format": FORMAT, "version": VERSION,
        "created": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "identified": bool(measurements.identified),
        "motors": [{"name": name, "design": design_digest(motor)} for name, motor in zip(fleet.names, fleet.motors)],
        "segments": {"field_amplitude": measurements.field_amplitude[keep].tolist(),
                     "frequency": measurements.frequency[keep].tolist(),
                     "duration": measurements.duration[keep].tolist(),
                     "displacement": measurements.displacement[keep].tolist()},
    }
    if fabrication is not None:
        document["fabrication"] = fabrication
    if learner is not None and learner.count:
        summaries = learner.describe(fleet.names)
        document["learned"] = {"form": learner.form, "motors": {
            name: {"step_out_scales": learner.helix_scale[row][learner.mask[row]].tolist(),
                   "propulsion": learner.propulsion[row][learner.mask[row]].tolist(), "summary": summaries[row]}
            for row, name in enumerate(fleet.names)}}
    return document


def checked_output_path(path, what: str = "calibration file") -> Path:
    """``path`` as a Path if a calibration may be written there (nothing, or a regular file, in a
    folder that takes it); else one line naming ``what`` (the selector's parameter, checked when it
    is set, or the writer's own check)."""
    path = checked_path(path, what)
    problem = output_file_problem(path)
    if problem:
        raise TugwarInputError(f"{what} {str(path)[:80]}: {problem}")
    return path


def write_calibration(path, fleet, measurements: Measurements, learner=None, fabrication: dict | None = None) -> Path:
    """Write the calibration to ``path`` (replacing that file whole: written beside it, then renamed,
    so a reader never sees half of one); every failure is one line."""
    path = checked_output_path(path)
    text = json.dumps(calibration_document(fleet, measurements, learner, fabrication), allow_nan=False) + "\n"
    temporary = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(descriptor, "w", encoding="utf-8") as handle:
            handle.write(text)
            os.fchmod(handle.fileno(), replaced_file_mode(path))  # mkstemp's 0600 would lock the group out
        os.replace(temporary, path)
        temporary = None
    except OSError as error:
        raise TugwarInputError(f"calibration file {path}: cannot write ({error.strerror or error})") from None
    finally:
        if temporary is not None:
            try:
                os.unlink(temporary)
            except OSError:
                pass
    return path


def _shown(value) -> str:
    """A value read from the file as JSON spells it, cut short."""
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _reject_constant(name: str):
    raise ValueError(f"{name} (allowed: finite numbers)")


def _unique_keys(pairs: list) -> dict:
    """A JSON object as a dict, refusing a key given twice (json lets the last one win silently; the
    YAML reader refuses it too)."""
    document = dict(pairs)
    if len(document) != len(pairs):
        seen = set()
        duplicate = next(key for key, _ in pairs if key in seen or seen.add(key))
        raise ValueError(f"duplicate key {duplicate[:60]!r} (allowed: each key once)")
    return document


def check_fabrication(block, fabrication: dict | None, where: str) -> None:
    """The file's ``fabrication`` block is well formed and, where both sides have one, the same draw:
    the same fabrication error per motor and, if any is not 0, the same seed."""
    here = f"{where}: fabrication"
    if not isinstance(block, dict) or not isinstance(block.get("fabrication_error"), dict):
        raise TugwarInputError(f"{here}: allowed: {{\"seed\": {SEED.allowed()}, \"fabrication_error\": "
                               f"{{name: {FABRICATION_ERROR.allowed()}, ...}}}}")
    check_keys(block, here, ("seed", "fabrication_error"), ("seed", "fabrication_error"))
    seed, errors = SEED.check(block["seed"], here, "seed"), block["fabrication_error"]
    for name, error in errors.items():
        FABRICATION_ERROR.check(error, f"{here}: fabrication_error", str(name)[:40])
    if fabrication is None:
        return
    other = [name for name, error in fabrication["fabrication_error"].items() if errors.get(name) != error]
    drawn = any(error > 0 for error in fabrication["fabrication_error"].values())
    if other or (drawn and seed != fabrication["seed"]):
        theirs = ", ".join(f"{name} {errors.get(name, 'none')}" for name in other) if other else f"seed {seed}"
        ours = (", ".join(f"{name} {fabrication['fabrication_error'][name]}" for name in other) if other
                else f"seed {fabrication['seed']}")
        raise TugwarInputError(f"{where}: measured on other simulated motors ({theirs}; this lab fabricates {ours}); "
                               "allowed: a calibration of this lab's motors")


def read_calibration(path, fleet, fabrication: dict | None = None) -> Measurements:
    """The measurements of the calibration file ``path``, in ``fleet``'s motor order; one line
    naming the file and what is wrong for anything that is not a calibration of this fleet (and,
    given a simulated lab's ``fabrication``, of these draws of its motors)."""
    path = checked_path(path, "calibration file")
    where = str(path)
    data = read_regular_file(path, "calibration file", MAX_CALIBRATION_BYTES)
    try:
        document = json.loads(data.decode("utf-8"), parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except UnicodeDecodeError:
        raise TugwarInputError(f"{where}: not UTF-8 text; allowed: a calibration file (JSON)") from None
    except (ValueError, RecursionError) as error:  # JSONDecodeError is a ValueError; so are 5000-digit integers
        raise TugwarInputError(f"{where}: not a calibration file: {str(error).splitlines()[0][:120]}") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise TugwarInputError(f"{where}: not a calibration file; allowed: JSON with \"format\": \"{FORMAT}\"")
    check_keys(document, where, KEYS, ("format", "version", "identified", "motors", "segments"))
    if not is_integer(document["version"]) or document["version"] != VERSION:
        raise TugwarInputError(f"{where}: version = {_shown(document['version'])}; allowed: {VERSION}")
    IDENTIFIED.check(document["identified"], where, "identified")
    motors = document["motors"]
    if not isinstance(motors, list) or len(motors) > MAX_FLEET or not all(
            isinstance(m, dict) and set(m) == {"name", "design"} and all(isinstance(v, str) for v in m.values())
            for m in motors):
        raise TugwarInputError(f"{where}: motors: allowed: a list of {{\"name\": text, \"design\": text}}, "
                               f"at most {MAX_FLEET}")
    names = [m["name"] for m in motors]
    if sorted(names) != sorted(fleet.names) or len(set(names)) != len(names):
        shown = ", ".join(n[:40] for n in names[:10]) + (", ..." if len(names) > 10 else "")
        raise TugwarInputError(f"{where}: a calibration of motors {shown}; this fleet is {', '.join(fleet.names)}")
    designs = {m["name"]: m["design"] for m in motors}
    changed = [name for name, motor in zip(fleet.names, fleet.motors) if designs[name] != design_digest(motor)]
    if changed:
        raise TugwarInputError(f"{where}: calibrated with other designs of {', '.join(changed)} (their motor files "
                               "changed since); allowed: a calibration of these designs")
    if "fabrication" in document:
        check_fabrication(document["fabrication"], fabrication, where)
    segments = document["segments"]
    if not isinstance(segments, dict):
        raise TugwarInputError(f"{where}: segments: allowed: a mapping of {', '.join(SEGMENT_KEYS)}")
    check_keys(segments, f"{where}: segments", SEGMENT_KEYS, SEGMENT_KEYS)
    rows, count = segments["displacement"], len(fleet.names)
    if not isinstance(rows, list) or len(rows) > MAX_SEGMENTS or len(rows) * count > MAX_CELLS:
        raise TugwarInputError(f"{where}: segments: displacement: allowed: a list of at most {MAX_SEGMENTS} rows "
                               f"(and {MAX_CELLS} numbers)")
    if not all(isinstance(row, list) and len(row) == count for row in rows):
        raise TugwarInputError(f"{where}: segments: displacement: allowed: rows of {count} numbers (one per motor, m)")
    section = f"{where}: segments"
    amplitude, frequency, duration = (SEGMENT_LIMITS[key].check_all(segments[key], section, key)
                                      for key in ("field_amplitude", "frequency", "duration"))
    moved = SEGMENT_LIMITS["displacement"].check_all([v for row in rows for v in row], section, "displacement")
    if not amplitude.size == frequency.size == duration.size == len(rows):
        raise TugwarInputError(f"{section}: {amplitude.size} amplitudes, {frequency.size} frequencies, "
                               f"{duration.size} durations and {len(rows)} displacement rows; allowed: one of each "
                               "per segment")
    position = {name: column for column, name in enumerate(names)}
    order = [position[name] for name in fleet.names]  # the file's columns in the fleet's order
    displacement = moved.reshape(len(rows), count)[:, order] if rows else np.zeros((0, count))
    return Measurements(count, amplitude, frequency, duration, displacement, document["identified"])
