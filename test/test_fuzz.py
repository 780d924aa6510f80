"""Hostile input through the command line: bad arguments, resource bombs, seeded mutations of YAML
and MCAP files.  Every case exits 0 or 2, prints at most one error line and never a traceback,
answers in bounded time, and writes nothing outside the output path it was given."""

import os
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tugwar_ros.cli.main import main

sys.path.insert(0, str(Path(__file__).parent))
from test_recover import write_recording  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MOTORS = REPO / "config" / "motors"
TUGWAR = os.path.join(os.path.dirname(sys.executable), "tugwar")
SECONDS = 60.0  # per case, on a busy two-core machine


def files_under(directory: Path) -> set:
    return {path for path in directory.rglob("*")}


def run_cli(capsys, arguments):
    started = time.monotonic()
    status = main([str(argument) for argument in arguments])
    elapsed = time.monotonic() - started
    captured = capsys.readouterr()
    assert elapsed < SECONDS, (arguments, elapsed)
    return status, captured.out, captured.err


def assert_refused(capsys, arguments, *words):
    status, _, error = run_cli(capsys, arguments)
    assert status == 2, (arguments, error)
    assert error.count("\n") == 1 and error.startswith("tugwar "), (arguments, error)
    for word in words:
        assert word in error, (arguments, error)


def alias_bomb() -> str:
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, 10)]
    return "\n".join(lines) + "\n"


def test_bad_arguments_and_resource_bombs_are_one_line(tmp_path, capsys):
    fig5 = str(MOTORS / "fig5.yaml")
    fifo = tmp_path / "motor_fifo.yaml"
    os.mkfifo(fifo)
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(alias_bomb())
    deep = tmp_path / "deep.yaml"
    deep.write_text("[" * 5000 + "]" * 5000)
    twice = tmp_path / "twice.yaml"
    twice.write_text((REPO / "config" / "lab.yaml").read_text() + "length_scale: 2.0e-6\n")
    many = tmp_path / "many.yaml"
    many.write_text("name: many\nhelices:\n" + "  - {chirality: 1, pitch_angle: 0.7, turns: 4, magnetization: 6}\n"
                    * 20000)
    before = files_under(tmp_path)
    cases = [
        (["montecarlo", "fig8", "--count", "1000000000", "--error", "0.05", "--seed", "1", "--range", "1", "2", "3"],
         ["--count = 1000000000 is out of range"]),
        (["montecarlo", "fig8", "--count", "4", "--error", "0.05", "--seed", "-1", "--range", "1", "2", "3"],
         ["--seed = -1"]),
        (["montecarlo", "fig8", "--count", "100000", "--error", "0.05", "--seed", "1", "--range", "1", "2", "30"],
         ["velocities with the coupled model"]),
        (["profile", fig5, "--range", "0.15", "30", "1000000"], ["1e+06 velocities with the coupled model"]),
        (["profile", fig5, "--range", "0.15", "30", "1000001"], ["COUNT = 1000001 is out of range"]),
        (["profile", fig5, "--range", "0", "1", "9" * 5000], ["COUNT", "must be an integer"]),
        (["profile", fig5, "--frequencies", "1e200"], ["frequency = 1e+200 is out of range"]),
        (["profile", fig5, "--frequencies", "1e300", "--format", "json"], ["out of range"]),
        (["profile", fig5, "--range", "0", "1", "3", "--out", tmp_path], ["--out", "is a directory"]),
        (["profile", fig5, "--range", "0", "1", "3", "--plot", tmp_path / "x.nosuchext"], ["unknown file type"]),
        (["profile", "/dev/zero", "--range", "0", "1", "3"], ["not a regular file"]),
        (["profile", "/dev/urandom", "--range", "0", "1", "3"], ["not a regular file"]),
        (["profile", fifo, "--range", "0", "1", "3"], ["not a regular file"]),
        (["profile", bomb, "--range", "0", "1", "3"], ["aliases expand it"]),
        (["profile", deep, "--range", "0", "1", "3"], ["nested more than 64 levels"]),
        (["profile", many, "--range", "0", "1", "3"], ["larger than"]),
        (["design", "--frequencies", ",".join(str(k + 1) for k in range(30)),
          "--velocities", ",".join(["0"] + ["0.01"] * 29), "--pitch-angle", "0.785"], ["30 transition points"]),
        (["record", "--chunk-seconds", "inf", "-o", tmp_path / "r.mcap"], ["--chunk-seconds = inf"]),
        (["record", "--queue-depth", "0", "-o", tmp_path / "r.mcap"], ["--queue-depth = 0"]),
        (["record", "--topics", "bad topic!!", "-o", tmp_path / "r.mcap"], ["'bad topic!!' is not a valid ROS topic"]),
        (["record", "--duration", "nan", "-o", tmp_path / "r.mcap"], ["--duration = nan"]),
        (["lab", "--domain-id", "-1"], ["--domain-id = -1 is out of range"]),
        (["lab", "--domain-id", "999"], ["--domain-id = 999 is out of range"]),
        (["lab", "--params-dir", tmp_path / "nosuch"], ["no such directory"]),
        (["lab", "--json", tmp_path], ["--json", "is a directory"]),
        (["lab", "--lab", twice], ["duplicate key 'length_scale'"]),
        (["lab", "--lab", bomb], ["aliases expand it"]),
        (["replay", tmp_path / "none.mcap", "--delay", "inf"], ["--delay = inf"]),
        (["recover", tmp_path / "none.mcap", tmp_path], ["no such file"]),
    ]
    for arguments, words in cases:
        assert_refused(capsys, arguments, *words)
    assert files_under(tmp_path) == before  # nothing written anywhere, not even a partial file


def mutate_text(text: str, rng: random.Random) -> str:
    pieces = ["&a", "*a", "1e-6", ": :", "[", "]", "{", "}", "- ", "\n  ", "\t", "!!python/object:os.system",
              "\x00", "'", '"', "nan", ".inf", "-1", "1e308", "9" * 400, "<<: *a", "~", "length_scale: 1\n", "? "]
    chars = list(text)
    for _ in range(rng.randint(1, 6)):
        position = rng.randrange(len(chars) + 1)
        action = rng.random()
        if action < 0.4:
            chars[position:position] = list(rng.choice(pieces))
        elif action < 0.7 and chars:
            del chars[position: position + rng.randint(1, 20)]
        else:
            chars[position:position] = list(text[rng.randrange(len(text)): rng.randrange(len(text))])
    return "".join(chars)


def test_mutated_motor_and_lab_files(tmp_path, capsys):
    rng = random.Random(20261213)
    motor_text = (MOTORS / "fig6.yaml").read_text()
    lab_text = (REPO / "config" / "lab.yaml").read_text().replace("motors/", str(MOTORS) + "/")
    outcomes = {0: 0, 2: 0}
    for trial in range(60):
        motor = tmp_path / f"motor{trial}.yaml"
        motor.write_text(mutate_text(motor_text, rng))
        out = tmp_path / f"profile{trial}.csv"
        before = files_under(tmp_path)
        status, _, error = run_cli(capsys, ["profile", motor, "--range", "0.5", "3", "3", "--model", "decoupled",
                                            "--out", out])
        assert status in (0, 2) and (status == 0 or error.count("\n") == 1), (motor.read_text(), error)
        assert files_under(tmp_path) - before <= {out}
        outcomes[status] += 1
    for trial in range(60):
        lab = tmp_path / f"lab{trial}.yaml"
        lab.write_text(mutate_text(lab_text, rng))
        from tugwar_ros.errors import TugwarInputError
        from tugwar_ros.io.lab_file import load_lab

        try:
            load_lab(lab)
            outcomes[0] += 1
        except TugwarInputError as error:
            assert "\n" not in str(error)
            outcomes[2] += 1
    assert outcomes[0] > 0 and outcomes[2] > 0  # the mutations reach both outcomes


def mutate_bytes(data: bytes, rng: random.Random) -> bytes:
    data = bytearray(data)
    for _ in range(rng.randint(1, 5)):
        action = rng.random()
        position = rng.randrange(len(data))
        if action < 0.4:
            length = rng.choice((1, 2, 8))
            data[position: position + length] = bytes(rng.getrandbits(8) for _ in range(length))
        elif action < 0.6:
            data[position + 1: position + 9] = rng.choice((2**63, 2**40, 0, 2**32 - 1)).to_bytes(8, "little")
        elif action < 0.8:
            del data[position: position + rng.randint(1, 4096)]
        else:
            data[position: position + 512] = bytes(min(512, len(data) - position))
    return bytes(data)


def test_mutated_recordings_through_report_and_recover(tmp_path, capsys):
    rng = random.Random(8031)
    source = tmp_path / "source" / "run.mcap"
    source.parent.mkdir()
    write_recording(source, chunks=10, per_chunk=20)
    original = source.read_bytes()
    for trial in range(40):
        work = tmp_path / f"trial{trial}"
        work.mkdir()
        broken = work / "broken.mcap"
        broken.write_bytes(mutate_bytes(original, rng))
        before = files_under(tmp_path)
        fixed = work / "fixed.mcap"
        status, out, error = run_cli(capsys, ["recover", broken, fixed])
        assert status in (0, 2) and (status == 2) == (error.count("\n") == 1), error
        assert files_under(tmp_path) - before <= {fixed}
        if status == 0:
            assert out.startswith("recovered ")
        if trial % 4 == 0:  # the report renders plots: a quarter of the files is enough
            report = work / "report"
            before = files_under(tmp_path)
            status, _, error = run_cli(capsys, ["report", broken, "--out", report])
            assert status in (0, 2), error
            assert all(path.is_relative_to(report) for path in files_under(tmp_path) - before)
    assert source.read_bytes() == original


@pytest.mark.subprocess
@pytest.mark.parametrize("arguments", [
    ["profile", "/dev/zero", "--range", "0", "1", "3"],
    ["montecarlo", "fig8", "--count", "1000000000", "--error", "0.05", "--seed", "1", "--range", "1", "2", "3"],
    ["lab", "--domain-id", "999"],
])
def test_a_real_process_prints_one_line_and_exits_2(tmp_path, arguments):
    result = subprocess.run([TUGWAR, *arguments], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and not list(tmp_path.iterdir())
