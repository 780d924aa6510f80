"""``tugwar report`` on a synthetic lab run: summary, per-motor results, bands, plots, HTML."""

import html
import json
from pathlib import Path

import pytest

from tugwar_ros.recording import metadata as mcap_metadata
from tugwar_ros.recording import qos as mcap_qos
from tugwar_ros.recording import schema as mcap_schema
from tugwar_ros.recording.writer import McapRecordingWriter

REPO = Path(__file__).resolve().parents[1]
LAB = REPO / "config" / "lab.yaml"
GOALS = {"low": (-2.0e-5, 0.0, 3.0e-5), "mid": (0.0, 0.0, -2.5e-5), "high": (2.0e-5, 0.0, 2.0e-5)}


def write_lab_run(path, seconds=4.0, publish_goals=True, attachments=lambda files: files,
                  staircase=(1.5, 4.0, -7.0, 0.5), selector_parameters=None):
    """Three motors moving linearly towards their goals (20 Hz), goals, a frequency staircase (100 Hz)."""
    from geometry_msgs.msg import Point, PointStamped, Pose, PoseStamped
    from rclpy.qos import QoSProfile
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    writer = McapRecordingWriter(path, chunk_size=8192, fsync=False)
    for name, data, media_type in attachments(mcap_metadata.lab_files(LAB)):
        writer.add_attachment(name, data, media_type)

    def channel(topic, type_name):
        schema = writer.add_schema(type_name, "ros2msg", mcap_schema.message_definition(type_name).encode())
        return writer.add_channel(topic, "cdr", schema, {"offered_qos_profiles": mcap_qos.profiles_yaml([QoSProfile(depth=10)]),
                                                        "topic_type_hash": mcap_schema.type_hash(type_name)})

    frequency = channel("/field/frequency", "std_msgs/msg/Float64")
    poses = {name: channel(f"/swimmers/{name}/pose", "geometry_msgs/msg/PoseStamped") for name in GOALS}
    goals = {name: channel(f"/swimmers/{name}/goal", "geometry_msgs/msg/PointStamped") for name in GOALS}
    start = 2_000_000_000
    for name, goal in GOALS.items() if publish_goals else ():
        writer.add_message(goals[name], start, start, serialize_message(PointStamped(point=Point(x=goal[0], y=goal[1], z=goal[2]))))
    steps = int(seconds * 100)
    for step in range(steps + 1):
        t = start + step * 10_000_000
        writer.add_message(frequency, t, t, serialize_message(Float64(data=staircase[step * len(staircase) // (steps + 1)])))
        if step % 5 == 0:
            fraction = step / steps
            for index, (name, goal) in enumerate(GOALS.items()):
                x0 = (-2.0e-5, 0.0, 2.0e-5)[index]
                position = Point(x=x0, y=0.0, z=goal[2] * fraction * 0.9)  # 90 % of the way
                writer.add_message(poses[name], t, t, serialize_message(PoseStamped(pose=Pose(position=position))))
    writer.add_metadata("tugwar_ros", mcap_metadata.run_metadata())
    writer.add_metadata("parameters/lab/selector", selector_parameters or {"goal_tolerance": "1.0e-06"})
    writer.close()


def test_report_summarizes_the_experiment(tmp_path):
    from tugwar_ros.recording.reader import read_summary
    from tugwar_ros.report import build_report
    from tugwar_ros.report.summary import summary_text

    path = tmp_path / "run.mcap"
    write_lab_run(path)
    out = tmp_path / "report"
    result = build_report(path, out)
    assert result["message_count"] == 3 + 401 + 3 * 81
    assert result["duration_s"] == pytest.approx(4.0)
    rates = {topic["topic"]: topic["rate_hz"] for topic in result["topics"]}
    assert rates["/field/frequency"] == pytest.approx(100.0) and rates["/swimmers/low/pose"] == pytest.approx(20.0)
    for name, goal in GOALS.items():
        motor = result["motors"][name]
        assert motor["samples"] == 81 and motor["goal_m"] == list(goal)
        assert motor["final_error_m"] == pytest.approx(abs(goal[2]) * 0.1, rel=1e-6)
    bands = result["bands_hz"]
    assert set(bands) == set(GOALS)
    # config/lab.yaml: bands about 1-2.4 Hz, 2.8-5 Hz, 5.6-9.5 Hz (either sense of rotation)
    centers = {name: max(abs(low + high) / 2 for low, high in ranges) for name, ranges in bands.items()}
    assert centers["low"] < centers["mid"] < centers["high"]
    assert 0.8 < centers["low"] < 3.0 and 2.5 < centers["mid"] < 5.5
    assert result["parameters"]["/lab/selector"] == {"goal_tolerance": "1.0e-06"}
    assert "lab/lab.yaml" in result["attachments"]
    for image in ("trajectories.png", "frequency.png"):
        data = (out / image).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000
        assert f'src="{image}"' in (out / "index.html").read_text()
    assert json.loads((out / "summary.json").read_text())["motors"]["mid"]["samples"] == 81
    assert "<td>/lab/selector</td><td>goal_tolerance</td><td>1.0e-06</td>" in (out / "index.html").read_text()
    text = summary_text(read_summary(path))
    assert "/swimmers/high/pose | geometry_msgs/msg/PoseStamped | count 81 | 20.0 Hz" in text


def test_report_command_and_bad_input(tmp_path, capsys):
    from tugwar_ros.cli.main import main

    path = tmp_path / "run.mcap"
    write_lab_run(path, seconds=1.0)
    assert main(["report", str(path)]) == 0
    output = capsys.readouterr().out
    assert "Messages:" in output and "motor low:" in output
    assert (tmp_path / "run_report" / "index.html").is_file()
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(path.read_bytes()[:3000])
    assert main(["report", str(truncated)]) == 2
    error = capsys.readouterr().err.strip()
    assert "tugwar recover" in error and "\n" not in error


def test_goals_from_the_saved_lab_file_when_not_published(tmp_path):
    from tugwar_ros.report import build_report

    path = tmp_path / "run.mcap"
    write_lab_run(path, seconds=1.0, publish_goals=False)
    result = build_report(path, tmp_path / "out")
    assert result["motors"]["mid"]["goal_m"] == [0.0, 0.0, -2.5e-5]  # config/lab.yaml
    assert result["motors"]["mid"]["final_error_m"] == pytest.approx(2.5e-5 * 0.1, rel=1e-6)


def test_report_of_a_recording_without_lab_topics(tmp_path):
    from tugwar_ros.report import build_report

    path = tmp_path / "other.mcap"
    writer = McapRecordingWriter(path, fsync=False)
    channel = writer.add_channel(
        "/chatter",
        "cdr",
        writer.add_schema(
            "std_msgs/msg/String", "ros2msg", mcap_schema.message_definition("std_msgs/msg/String").encode()
        ),
        {},
    )
    writer.add_message(channel, 1, 1, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00")
    writer.close()
    result = build_report(path, tmp_path / "out")
    assert result["motors"] == {} and result["images"] == []
    assert "/chatter" in (tmp_path / "out" / "index.html").read_text()


def test_report_without_the_motor_files_says_why_it_has_no_bands(tmp_path, capsys):
    from tugwar_ros.report import build_report

    def lab_without_its_motor(files):
        """The lab names a motor file that was not saved and exists nowhere else."""
        return [(name, data.replace(b"motors/lab_low.yaml", b"motors/lost_low.yaml"), media_type)
                for name, data, media_type in files if name != "motors/lab_low.yaml"]

    path = tmp_path / "run.mcap"
    write_lab_run(path, attachments=lab_without_its_motor)
    result = build_report(path, tmp_path / "report")
    assert result["bands_hz"] == {}
    warning = capsys.readouterr().err.strip().splitlines()
    assert len(warning) == 1 and warning[0].startswith("tugwar report: warning: no operating bands:")
    assert "lost_low.yaml" in warning[0]
    assert (tmp_path / "report" / "index.html").is_file()


def test_bands_are_the_selectors_own_whatever_frequencies_the_run_visited(tmp_path):
    """A run that never left 0.5-1.5 Hz still shows every motor's band, and it is the band the
    selector itself logs at start: the report rebuilds its robust table from the recorded
    max_frequency, frequency_resolution, min_selectivity, robustness and model (it had left out
    the robustness: 1.02-2.80 Hz against the selector's 1.08-2.66 Hz)."""
    from tugwar_ros.control import Planner, Settings
    from tugwar_ros.control.tables import operating_band
    from tugwar_ros.fleets import lab_fleet_model
    from tugwar_ros.io.lab_file import load_lab
    from tugwar_ros.report import build_report

    lab = load_lab(LAB)
    slow = tmp_path / "slow.mcap"
    write_lab_run(slow, seconds=1.0, staircase=(1.5, 0.5))
    bands = build_report(slow, tmp_path / "slow")["bands_hz"]
    for robustness, report in ((Settings().robustness, bands), (0.0, None)):
        planner = Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings(robustness=robustness))
        log = []
        planner.ensure_table(lab.reference_field, log)
        if report is None:
            unrobust = tmp_path / "unrobust.mcap"
            write_lab_run(unrobust, seconds=1.0, staircase=(1.5, 0.5), selector_parameters={"robustness": "0.0"})
            report = build_report(unrobust, tmp_path / "unrobust")["bands_hz"]
        for row, name in enumerate(lab.names):
            low, high, _ = operating_band(planner.table, row, planner.settings.min_selectivity)
            assert report[name] == [(-high, -low), (low, high)], (robustness, name)
            assert f"{name} {low:.2f}-{high:.2f} Hz" in log[0][1]  # what the selector logs
    assert bands["low"] != report["low"]  # the robustness window narrows the band
    assert max(high for _, high in bands["high"]) > 5.0  # far above anything the run commanded

    narrow = tmp_path / "narrow.mcap"  # a selector told to stay below 4 Hz: 'high' has no band there
    write_lab_run(
        narrow,
        seconds=1.0,
        staircase=(1.5, 0.5),
        selector_parameters={"max_frequency": "4.0", "frequency_resolution": "0.01", "min_selectivity": "5.0"},
    )
    narrow_bands = build_report(narrow, tmp_path / "narrow")["bands_hz"]
    assert "high" not in narrow_bands and max(h for _, h in narrow_bands["mid"]) <= 4.0
    assert narrow_bands["low"][1][0] == pytest.approx(bands["low"][1][0], abs=0.02)


def test_attachment_names_never_become_paths(tmp_path):
    """A recording whose attachment names climb out of any directory (or are absolute) writes nothing
    outside the report directory: the lab and motor files are read from memory."""
    from tugwar_ros.report import build_report

    target = tmp_path / "victim" / "pwned.yaml"
    climbing = "motors/" + "../" * 40 + str(target).lstrip("/")

    def hostile(files):
        files = list(files)
        lab_name, lab_data, _ = files[0]
        motor_name, motor_data, _ = files[1]
        return files + [(climbing, motor_data, "application/yaml"),
                        ("motors/" + str(tmp_path / "absolute.yaml"), motor_data, "application/yaml"),
                        ("lab/../../" + str(tmp_path / "lab_copy.yaml").lstrip("/"), lab_data, "application/yaml")]

    path = tmp_path / "run.mcap"
    write_lab_run(path, attachments=hostile)
    before = sorted(p for p in tmp_path.rglob("*"))
    result = build_report(path, tmp_path / "report")
    after = sorted(p for p in tmp_path.rglob("*") if not p.is_relative_to(tmp_path / "report"))
    assert after == [p for p in before if not p.is_relative_to(tmp_path / "report")]
    assert not target.exists() and not (tmp_path / "victim").exists()
    assert set(result["bands_hz"]) == set(GOALS)  # the bands still come from the saved lab, in memory


def test_html_escapes_everything_from_the_recording(tmp_path):
    from tugwar_ros.report import build_report

    script = '<img src=x onerror="alert(1)">'
    path = tmp_path / "run.mcap"
    write_lab_run(path, attachments=lambda files: list(files) + [("files/" + script, b"x", "text/plain")],
                  selector_parameters={"goal_tolerance": script})
    build_report(path, tmp_path / "report")
    page = (tmp_path / "report" / "index.html").read_text()
    assert script not in page and "<img src=x" not in page
    assert page.count("&lt;img src=x onerror=&quot;alert(1)&quot;&gt;") == 2


def test_recorded_selector_settings_cannot_make_the_band_table_huge(tmp_path, capsys):
    from tugwar_ros.report import build_report

    path = tmp_path / "run.mcap"
    write_lab_run(path, seconds=1.0, selector_parameters={"max_frequency": "1000", "frequency_resolution": "1e-4"})
    assert build_report(path, tmp_path / "report")["bands_hz"] == {}
    error = capsys.readouterr().err
    assert "the recorded selector settings: max_frequency 1000 Hz / frequency_resolution 0.0001 Hz = 1e+07" in error
    assert "allowed: at most 10000 points" in error


def test_report_says_how_many_messages_were_unreadable(tmp_path, capsys):
    from mcap.reader import make_reader

    from tugwar_ros.report import build_report

    path = tmp_path / "run.mcap"
    write_lab_run(path)
    with open(path, "rb") as stream:
        indexes = sorted(make_reader(stream).get_summary().chunk_indexes, key=lambda index: index.chunk_start_offset)
    data = bytearray(path.read_bytes())
    inside = indexes[3].chunk_start_offset + indexes[3].chunk_length - 20
    data[inside: inside + 8] = b"\xde\xad\xbe\xef" * 2
    path.write_bytes(bytes(data))
    result = build_report(path, tmp_path / "report")
    counted = sum(motor["samples"] for motor in result["motors"].values())
    poses = sum(topic["count"] for topic in result["topics"] if topic["topic"].endswith("/pose"))
    assert 0 < counted < poses and result["damaged_chunks"] == 1
    frequencies = sum(topic["count"] for topic in result["topics"] if topic["topic"] == "/field/frequency")
    goals = sum(topic["count"] for topic in result["topics"] if topic["topic"].endswith("/goal"))
    assert result["unreadable_messages"] > 0
    warning = capsys.readouterr().err.strip().splitlines()
    said = f"{result['unreadable_messages']} messages in 1 damaged chunk(s) were unreadable"
    assert len(warning) == 1 and said in warning[0]
    assert result["unreadable_messages"] <= poses + frequencies + goals - counted


@pytest.mark.parametrize("lab_text", [
    b"fleet: 5\n",  # not a list
    b"fleet: [{name: [1], goal: [0, 0, 1]}]\n",  # a name that is not a string
    b"fleet: [{name: low, goal: [0, 0, " + b"9" * 400 + b"]}]\n",  # a goal no float holds
])
def test_a_hostile_recorded_lab_leaves_the_report_without_its_goals(tmp_path, lab_text):
    """The saved lab file is data: a fleet that is not a list, a name that is not a string, a goal of
    400 digits give a report without the lab's goals, not a traceback."""
    from tugwar_ros.report import build_report

    path = tmp_path / "run.mcap"
    write_lab_run(path, publish_goals=False,
                  attachments=lambda files: [("lab/lab.yaml", lab_text, "application/yaml")] + list(files)[1:])
    result = build_report(path, tmp_path / "report")
    assert all(motor["goal_m"] is None and motor["reached"] is None for motor in result["motors"].values())


def test_a_goal_without_poses_and_an_unwritable_summary(tmp_path):
    """A motor whose goal was recorded but no pose has no final error and no 'reached' (it crashed on
    None <= tolerance); a summary.json that cannot be written is one line."""
    from geometry_msgs.msg import Point, PointStamped
    from rclpy.serialization import serialize_message

    from tugwar_ros.errors import TugwarInputError
    from tugwar_ros.report import build_report

    path = tmp_path / "goal_only.mcap"
    writer = McapRecordingWriter(path, fsync=False)
    schema = writer.add_schema("geometry_msgs/msg/PointStamped", "ros2msg",
                               mcap_schema.message_definition("geometry_msgs/msg/PointStamped").encode())
    goal = writer.add_channel("/swimmers/beta/goal", "cdr", schema, {})
    writer.add_message(goal, 1_000_000_000, 1_000_000_000, serialize_message(PointStamped(point=Point(z=1e-5))))
    writer.close()
    result = build_report(path, tmp_path / "report")
    assert result["motors"]["beta"]["final_error_m"] is None and result["motors"]["beta"]["reached"] is None
    (tmp_path / "blocked" / "summary.json").mkdir(parents=True)
    with pytest.raises(TugwarInputError, match="cannot write .*summary.json"):
        build_report(path, tmp_path / "blocked")


def test_two_motor_files_of_one_name_stay_apart(tmp_path):
    """a/m.yaml and b/m.yaml were both saved as motors/m.yaml, and the report rebuilt both motors from
    one of them; now the second is saved under the lab's text for it and each band is its own."""
    import yaml

    from tugwar_ros.report import build_report

    for folder, motor in (("a", "lab_low"), ("b", "lab_high")):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "m.yaml").write_text((REPO / "config" / "motors" / f"{motor}.yaml").read_text())
    lab = yaml.safe_load(LAB.read_text())
    lab["fleet"] = [dict(lab["fleet"][0], motor="a/m.yaml"), dict(lab["fleet"][2], motor="b/m.yaml")]
    lab_path = tmp_path / "lab.yaml"
    lab_path.write_text(yaml.safe_dump(lab))
    files = mcap_metadata.lab_files(lab_path)
    assert [name for name, _, _ in files] == ["lab/lab.yaml", "motors/m.yaml", "motors/b/m.yaml"]
    path = tmp_path / "run.mcap"
    write_lab_run(path, attachments=lambda _: files)
    bands = build_report(path, tmp_path / "report")["bands_hz"]
    assert set(bands) == {"low", "high"} and bands["low"] != bands["high"]
    assert max(high for _, high in bands["low"]) < min(low for low, _ in bands["high"] if low > 0)


def test_a_fifo_or_an_overlong_name_as_the_recording_is_one_line(tmp_path, capsys):
    """A FIFO is opened without blocking and refused (report and replay hung on it, deaf to SIGTERM);
    a name longer than the file system takes is refused, not an OSError."""
    import os
    import time

    from tugwar_ros.cli.main import main

    fifo = tmp_path / "fifo.mcap"
    os.mkfifo(fifo)
    for argv, words in ((["report", str(fifo)], "not a regular file"),
                        (["replay", str(fifo), "--delay", "0"], "not a regular file"),
                        (["report", "x" * 300 + ".mcap"], "too long"),
                        (["replay", "x" * 300 + ".mcap"], "too long")):
        started = time.monotonic()
        assert main(argv) == 2, argv
        assert time.monotonic() - started < 30
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and words in error, (argv, error)


def test_non_finite_numbers_in_a_recording_are_left_out_and_counted(tmp_path, capsys):
    """A goal with x = NaN and a pose at infinity are left out (counted, said on stderr): summary.json
    stays strict JSON (it held "final_error_m": NaN)."""
    from geometry_msgs.msg import Point, PointStamped, Pose, PoseStamped
    from rclpy.serialization import serialize_message

    from tugwar_ros.report import build_report

    path = tmp_path / "nan.mcap"
    writer = McapRecordingWriter(path, fsync=False)

    def channel(topic, type_name):
        schema = writer.add_schema(type_name, "ros2msg", mcap_schema.message_definition(type_name).encode())
        return writer.add_channel(topic, "cdr", schema, {})

    goal, pose = channel("/swimmers/a/goal", "geometry_msgs/msg/PointStamped"), channel(
        "/swimmers/a/pose", "geometry_msgs/msg/PoseStamped")
    writer.add_message(goal, 1_000_000_000, 1_000_000_000, serialize_message(PointStamped(point=Point(x=float("nan")))))
    writer.add_message(goal, 1_000_000_001, 1_000_000_001, serialize_message(PointStamped(point=Point(z=1e-5))))
    for k in range(5):
        z = float("inf") if k == 4 else 2e-6 * k
        t = 1_000_000_000 + 10_000_000 * (k + 1)
        writer.add_message(pose, t, t, serialize_message(PoseStamped(pose=Pose(position=Point(z=z)))))
    writer.close()
    result = build_report(path, tmp_path / "report")
    assert result["non_finite_messages"] == 2 and result["motors"]["a"]["samples"] == 4
    assert result["motors"]["a"]["final_error_m"] == pytest.approx(1e-5 - 6e-6)
    json.loads((tmp_path / "report" / "summary.json").read_text(),
               parse_constant=lambda name: pytest.fail(f"summary.json holds {name}"))
    assert "left out 2 messages with a NaN or infinite frequency, position or goal" in capsys.readouterr().err


@pytest.mark.subprocess
def test_report_runs_without_an_ament_index(tmp_path):
    """Reading a recording needs the message classes, not the ament index: with AMENT_PREFIX_PATH
    unset the report is written (it raised OSError once type names were checked against the index)."""
    import os
    import subprocess
    import sys

    path = tmp_path / "run.mcap"
    write_lab_run(path, seconds=1.0)
    environment = {key: value for key, value in os.environ.items() if key != "AMENT_PREFIX_PATH"}
    result = subprocess.run([sys.executable, "-m", "tugwar_ros.cli.main", "report", str(path), "--out",
                             str(tmp_path / "report")], capture_output=True, text=True, timeout=120, env=environment)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "report" / "summary.json").is_file() and "Traceback" not in result.stderr


def _status(mode, stamp, decided_on, **values):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    array = DiagnosticArray()
    seconds, nanoseconds = divmod(int(round(stamp * 1e9)), 1_000_000_000)
    array.header.stamp = Time(sec=seconds, nanosec=nanoseconds)
    pairs = {"mode": mode, "strategy": "simultaneous", "decision_stamp_s": decided_on, **values}
    array.status.append(DiagnosticStatus(name="selector", values=[KeyValue(key=k, value=v) for k, v in pairs.items()]))
    array.status.append(DiagnosticStatus(name="selector/low", values=[KeyValue(key="reached", value="false")]))
    return array


def write_statuses(path, statuses):
    from rclpy.qos import QoSProfile
    from rclpy.serialization import serialize_message

    writer = McapRecordingWriter(path, chunk_size=8192, fsync=False)
    type_name = "diagnostic_msgs/msg/DiagnosticArray"
    schema = writer.add_schema(type_name, "ros2msg", mcap_schema.message_definition(type_name).encode())
    channel = writer.add_channel("/selector/status", "cdr", schema,
                                 {"offered_qos_profiles": mcap_qos.profiles_yaml([QoSProfile(depth=10)]),
                                  "topic_type_hash": mcap_schema.type_hash(type_name)})
    for index, status in enumerate(statuses):
        writer.add_message(channel, 1_000_000_000 + index, 0, serialize_message(status))
    writer.close()


def test_the_selectors_last_word_and_its_decisions_latency(tmp_path, capsys):
    """The report says how the selector ended (failed: why, which motors), counts its decisions once
    each (the heartbeat's repeats share their stamp) and times them from their poses' stamps."""
    from tugwar_ros.cli.main import main
    from tugwar_ros.report import build_report

    statuses = [_status("waiting", 0.012, "")]
    statuses += [_status("moving", 0.05 * k + 0.001 * (k % 4), f"{0.05 * k:.9f}") for k in range(1, 101)]
    statuses += [_status("moving", 5.2, f"{0.05 * 100:.9f}")]  # a heartbeat repeat: not a decision
    statuses += [_status("moving", 5.3, "not a number"), _status("moving", 5.35, "nan")]  # counted, not timed
    statuses += [_status("failed", 5.4, "5.350000000", failure="time_limit 5 s reached" + "!" * 10_000,
                         failed_motors="low,mid", stale_poses="3", rejected_poses="x" * 100)]
    path = tmp_path / "run.mcap"
    write_statuses(path, statuses)
    selector = build_report(path, tmp_path / "out")["selector"]
    assert selector["mode"] == "failed" and selector["failed_motors"] == ["low", "mid"]
    assert selector["failure"].startswith("time_limit 5 s reached") and len(selector["failure"]) == 500
    assert selector["stale_poses"] == 3 and selector["rejected_poses"] is None
    assert selector["decisions"] == 100 + 3
    latency = selector["decision_latency_s"]
    assert latency["median"] == pytest.approx(0.002, abs=1e-6) and latency["max"] == pytest.approx(0.05, abs=1e-6)
    assert main(["report", str(path), "--out", str(tmp_path / "again")]) == 0
    line = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("selector:"))
    assert line.startswith("selector: failed: time_limit 5 s reached") and "(low, mid); 103 decisions, 2.0 ms" in line
    assert "3 stale poses skipped" in line
    assert "selector: failed: time_limit" in (tmp_path / "again" / "index.html").read_text()
    # a recording without the selector says so
    write_lab_run(tmp_path / "plain.mcap", seconds=1.0)
    assert build_report(tmp_path / "plain.mcap", tmp_path / "plain")["selector"] is None


def test_a_fleet_too_large_to_label_gets_a_note_instead_of_a_legend():
    """Thousands of motors drew a legend of thousands of entries (and a warning): beyond
    MAX_LEGEND_ENTRIES lines the plot says how many there are instead."""
    from tugwar_ros.plotting import MAX_LEGEND_ENTRIES, legend, plt

    for count in (3, MAX_LEGEND_ENTRIES + 1):
        figure, axes = plt.subplots()
        try:
            for row in range(count):
                axes.plot([0, 1], [row, row], label=f"m{row}")
            legend(axes, count)
            assert (axes.get_legend() is not None) == (count <= MAX_LEGEND_ENTRIES)
            notes = [text.get_text() for text in axes.texts]
            assert notes == ([] if count <= MAX_LEGEND_ENTRIES else [f"{count} motors: too many to label"])
        finally:
            plt.close(figure)


def test_the_verdict_judges_the_end_of_the_recording_and_says_so(tmp_path, capsys):
    """Every motor is judged by its last pose (here 90 % of the way: 3, 2.5 and 2 um short, all far off
    at the start) against the recorded goal_tolerance; the line says it is the end and whose poses."""
    from tugwar_ros.cli.main import main
    from tugwar_ros.report import build_report

    where = "at the end of the recording (the last poses), by the per-motor poses (swimmers/<name>/pose): "
    for tolerance, verdict in (("2.6e-06", "NOT every motor within 2.6 um of its goal: low 3.00 um off"),
                               ("5.0e-06", "every motor within 5 um of its goal")):
        path = tmp_path / f"run{tolerance}.mcap"
        write_lab_run(path, seconds=1.0, selector_parameters={"goal_tolerance": tolerance})
        result = build_report(path, tmp_path / f"report{tolerance}")
        assert result["verdict"] == where + verdict
        assert main(["report", str(path), "--out", str(tmp_path / f"again{tolerance}")]) == 0
        assert where + verdict in capsys.readouterr().out.splitlines()
        assert html.escape(where + verdict) in (tmp_path / f"again{tolerance}" / "index.html").read_text()
    write_statuses(tmp_path / "statuses.mcap", [_status("holding", 1.0, "1.0")])
    assert build_report(tmp_path / "statuses.mcap", tmp_path / "none")["verdict"] == (
        "at the end of the recording: no motor with both a goal and poses, nothing judged")


def test_a_rate_needs_three_messages_over_a_microsecond_at_least():
    """Two messages 1 ns apart are not 1 GHz: the summary shows '-' (and summary.json null) for a
    topic with fewer than three messages or a recording shorter than a microsecond."""
    from tugwar_ros.recording.reader import CountSource, RecordingSummary, TopicSummary
    from tugwar_ros.report.summary import summary_text, topic_rate

    def topic(name, count):
        return TopicSummary(name, "std_msgs/msg/Float64", count, 1, "ros2msg", "cdr")

    pair, many = topic("/pair", 2), topic("/many", 401)
    instant = RecordingSummary(Path("x.mcap"), 1, "ros2", "tugwar", 2, 0, 1, 1, "zstd", [pair], count_source=CountSource.SCAN)
    assert "| count 2 | - Hz" in summary_text(instant) and topic_rate(pair, instant.duration_seconds) is None
    run = RecordingSummary(Path("x.mcap"), 1, "ros2", "tugwar", 403, 0, 4_000_000_000, 1, "zstd", [pair, many],
                           count_source=CountSource.SCAN)
    assert topic_rate(pair, run.duration_seconds) is None and topic_rate(many, run.duration_seconds) == 100.0
    assert "/many | std_msgs/msg/Float64 | count 401 | 100.0 Hz" in summary_text(run)
    assert topic_rate(many, 1e-9) is None
