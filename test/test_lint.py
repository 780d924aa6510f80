"""The project's one style: ruff (as ament_flake8 is for other ROS packages), configured in ruff.toml."""

import subprocess
import sys

from conftest import REPO


def test_ruff_finds_nothing():
    result = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise",
                             str(REPO)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, f"ruff check found:\n{result.stdout}{result.stderr}"
