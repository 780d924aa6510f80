"""bench/bench_paired.py: its parameters are the selector's (same names, same allowed values), its
paired statistics say faster, slower and even as they are, and a real pair of trials runs."""

import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO

sys.path.insert(0, str(REPO / "bench"))
import bench_paired  # noqa: E402


def test_a_setting_is_parsed_as_the_selector_parameter_takes_it():
    assert bench_paired.parse_setting("fleet_stop_fraction=0.85") == ("fleet_stop_fraction", 0.85)
    assert bench_paired.parse_setting("max_corrections=3") == ("max_corrections", 3)
    assert bench_paired.parse_setting("learn=False") == ("learn", False)
    assert bench_paired.parse_setting("model=mean-field") == ("model", "mean-field")


@pytest.mark.parametrize("text, says", [
    ("fleet_stop_fraction=2", "out of range; allowed: 0.05 .. 1"),
    ("learn=maybe", "learn takes true or false"),
    ("max_corrections=1.5", "max_corrections takes 0 .. 100"),
    ("model=exact", "allowed: "),
    ("strategy=sequential", "NAME one of"),  # --strategy says which, for both runs
    ("time_limit=10", "NAME one of"),  # the trials' sim duration
    ("no_such_parameter=1", "NAME one of"),
    ("fleet_stop_fraction", "allowed: NAME=VALUE"),
])
def test_a_bad_setting_says_what_is_allowed(text, says):
    with pytest.raises(ValueError, match="^--set") as raised:
        bench_paired.parse_setting(text)
    assert says in str(raised.value)


def test_paired_statistics_see_a_change_and_no_change():
    rng = np.random.default_rng(3)
    default = rng.uniform(20.0, 200.0, 40)
    ok = np.ones(40, dtype=bool)
    same = bench_paired.paired_statistics(default, default.copy(), ok, ok, rng)
    assert (same["faster"], same["slower"], same["mean"], same["low"], same["high"]) == (0, 0, 0.0, 0.0, 0.0)
    changed = default * np.exp(rng.normal(-0.1, 0.05, 40))  # 10 % faster, with scatter
    faster = bench_paired.paired_statistics(default, changed, ok, ok, rng)
    assert faster["faster"] > 30 and faster["low"] < faster["mean"] < faster["high"] < 0
    assert faster["mean"] == pytest.approx(np.mean(np.log(changed / default)))
    failed = ok.copy()
    failed[:5] = False  # runs the change did not place are left out of the ratio, not counted as fast
    assert bench_paired.paired_statistics(default, changed, ok, failed, rng)["pairs"] == 35


@pytest.mark.slow
@pytest.mark.subprocess
def test_one_pair_of_trials_runs_and_reports():
    run = subprocess.run([sys.executable, str(REPO / "bench" / "bench_paired.py"), "--set", "learn=false",
                          "--size", "2", "--trials", "1", "--seeds", "1", "--jobs", "1"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert "against learn=False" in lines[0] and lines[1].startswith("machine: numpy ")
    assert lines[3].split()[0] == "1" and "(" in lines[3]


@pytest.mark.subprocess
def test_no_setting_is_refused_in_one_line():
    run = subprocess.run([sys.executable, str(REPO / "bench" / "bench_paired.py")], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2 and "at least one parameter" in run.stderr and "Traceback" not in run.stderr


@pytest.mark.subprocess
def test_a_table_too_large_is_refused_before_any_trial():
    run = subprocess.run([sys.executable, str(REPO / "bench" / "bench_paired.py"), "--set", "max_frequency=1000",
                          "--set", "frequency_resolution=1e-4"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert run.stderr.strip().splitlines()[-1].startswith(
        "bench_paired.py: error: --set max_frequency=1000 frequency_resolution=1e-4: ")
