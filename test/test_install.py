"""Both installs: pip editable (console commands) and colcon build (what `ros2 run` finds)."""

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

BIN = Path(sys.executable).parent


def declared_executables():
    """The EXECUTABLES dict of setup.py, read without running it."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "EXECUTABLES":
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no EXECUTABLES")


def setup_keyword(keyword: str):
    """A literal keyword argument of setup() in setup.py, read without running it."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "setup":
            for argument in node.keywords:
                if argument.arg == keyword:
                    return ast.literal_eval(argument.value)
    raise AssertionError(f"setup.py's setup() has no literal {keyword}")


def package_xml_depends(kind: str) -> set[str]:
    import xml.etree.ElementTree as ElementTree

    root = ElementTree.parse(REPO / "package.xml").getroot()
    return {element.text.strip() for element in root.iter(kind)}


# The rosdep key of each PyPI requirement of setup.py, or None where rosdistro has none (docs/install.md
# says to pip install those); mcap, zstandard and lz4 come with mcap-ros2-support's pip key.
ROSDEP_KEY = {
    "setuptools": "python3-setuptools", "numpy": "python3-numpy", "scipy": "python3-scipy",
    "numba": "python3-numba", "pyyaml": "python3-yaml", "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm",
    "mcap-ros2-support": "mcap-ros2-support", "mcap": None, "zstandard": None, "lz4": None,
    "foxglove-sdk": None, "dask": None, "distributed": None,
    "pytest": "python3-pytest", "pytest-xdist": "python3-pytest-xdist", "pytest-timeout": "python3-pytest-timeout",
    "websockets": "python3-websockets", "ruff": "python3-ruff-pip",
}
# Keys rosdep resolves for ROS 2 Jazzy on Ubuntu, checked in github.com/ros/rosdistro at commit 8468e88
# (2026-08-22): the Python ones in rosdep/python.yaml (each with an ubuntu rule; the -pip ones and
# mcap-ros2-support install with pip), the ROS packages released in jazzy/distribution.yaml. A key added
# to package.xml is checked there and added here.
ROSDISTRO_KEYS = {
    "python3-setuptools", "python3-numpy", "python3-scipy", "python3-numba", "python3-yaml",
    "python3-matplotlib", "python3-tqdm", "python3-pytest", "python3-pytest-xdist", "python3-pytest-timeout",
    "python3-websockets", "python3-ruff-pip", "mcap-ros2-support",
    "rclpy", "std_msgs", "std_srvs", "geometry_msgs", "sensor_msgs", "visualization_msgs", "rosgraph_msgs",
    "diagnostic_msgs", "rcl_interfaces", "builtin_interfaces", "ament_index_python", "launch", "launch_ros",
    "launch_xml", "ros2launch",
}
ROS_PACKAGE_KEYS = ROSDISTRO_KEYS - {key for key in ROSDEP_KEY.values() if key}


def requirement_name(requirement: str) -> str:
    return requirement.lower().replace("_", "-")


def package_xml_python_keys(kind: str) -> set[str]:
    return package_xml_depends(kind) - ROS_PACKAGE_KEYS


def test_package_xml_declares_what_setup_py_requires():
    """Every requirement of setup.py has its rosdep key in package.xml, or is one rosdistro has no key for."""
    for kind, requirements in (("exec_depend", setup_keyword("install_requires")),
                               ("test_depend", setup_keyword("extras_require")["test"])):
        names = {requirement_name(requirement) for requirement in requirements}
        assert names <= set(ROSDEP_KEY), f"no rosdep key (or None) in ROSDEP_KEY for {names - set(ROSDEP_KEY)}"
        assert package_xml_python_keys(kind) == {ROSDEP_KEY[name] for name in names} - {None}, kind


def test_every_rosdep_key_in_package_xml_is_one_rosdistro_defines():
    """rosdep install stops at a key rosdistro does not define (unresolved), so every key package.xml
    declares is in the list verified there."""
    declared = set()
    for kind in ("depend", "exec_depend", "build_depend", "build_export_depend", "test_depend", "buildtool_depend"):
        declared |= package_xml_depends(kind)
    assert declared, "package.xml declares no dependency"
    assert not declared - ROSDISTRO_KEYS, f"not rosdep keys in rosdistro: {sorted(declared - ROSDISTRO_KEYS)}"


def test_install_md_says_what_to_pip_install_where_rosdep_has_no_key():
    """docs/install.md's rosdep recipe has a pip install line naming every requirement without a key
    (mcap, zstandard and lz4 come with the mcap-ros2-support key)."""
    text = (REPO / "docs" / "install.md").read_text()
    recipe = text[text.index("rosdep install --from-paths"):]
    line = next(line for line in recipe.splitlines() if line.startswith("pip install"))
    keyless = {name for name, key in ROSDEP_KEY.items() if key is None} - {"mcap", "zstandard", "lz4", "dask"}
    assert keyless <= set(line.split("#")[0].split()), f"docs/install.md: {line!r} does not pip install {keyless}"


def test_every_imported_package_is_declared():
    """Each module the package imports is the standard library, a ROS package in package.xml, or a
    PyPI distribution in install_requires (what made `ros2 run` fail with "No module named 'scipy'")."""
    from importlib.metadata import packages_distributions

    distributions = packages_distributions()
    requires = {name.lower().replace("_", "-") for name in setup_keyword("install_requires")}
    ros_depends = package_xml_depends("exec_depend")
    imported = set()
    for path in (REPO / "tugwar_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                imported.add(node.module.split(".")[0])
    undeclared = []
    for module in sorted(imported - set(sys.stdlib_module_names) - {"tugwar_ros", "__future__"}):
        names = [name.lower().replace("_", "-") for name in distributions.get(module, [])]
        assert names, f"{module} is imported but not installed"
        if any(name.startswith("ros-") for name in names):
            if module not in ros_depends:
                undeclared.append(f"{module} (ROS package: exec_depend)")
        elif not set(names) & requires:
            undeclared.append(f"{module} (from {names[0]}: install_requires and package.xml)")
    assert not undeclared, f"imported but not declared: {undeclared}"


@pytest.mark.subprocess
def test_pip_install_puts_every_executable_on_path():
    from importlib.metadata import entry_points

    scripts = {entry.name: entry.value for entry in entry_points(group="console_scripts")}
    for name, target in declared_executables().items():
        assert scripts.get(name) == target, f"{name} is not installed as a console command"
        assert (BIN / name).is_file()
    result = subprocess.run([str(BIN / "tugwar"), "--version"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "tugwar_ros" in result.stdout


def test_package_layout_for_ament():
    assert (REPO / "resource" / "tugwar_ros").is_file()
    config = (REPO / "setup.cfg").read_text()
    assert "script_dir=$base/lib/tugwar_ros" in config and "install_scripts=$base/lib/tugwar_ros" in config
    package = (REPO / "package.xml").read_text()
    assert '<package format="3">' in package and "<build_type>ament_python</build_type>" in package


# the tests on the colcon workspace: on one pytest-xdist worker, so it is built once; the first of
# them carries the build (up to 300 s) in its time
def colcon_test(test):
    for mark in (pytest.mark.install, pytest.mark.subprocess, pytest.mark.slow, pytest.mark.xdist_group("colcon_install"),
                 pytest.mark.timeout(900)):
        test = mark(test)
    return test


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    colcon = shutil.which("colcon", path=str(BIN)) or shutil.which("colcon")
    assert colcon, "colcon is installed by scripts/bootstrap.sh (requirements-ros.txt)"
    workspace = tmp_path_factory.mktemp("workspace")
    ignore = shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "runs", "figures",
                                    "__pycache__", "*.egg-info", ".pytest_cache")
    shutil.copytree(REPO, workspace / "src" / "tugwar_ros", ignore=ignore)
    result = subprocess.run(
        [colcon, "build", "--base-paths", "src", "--build-base", "build", "--install-base", "install"],
        cwd=workspace, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return workspace / "install"


def run_in_install(install: Path, code: str):
    """Python in an environment with the colcon install sourced, as `ros2 run` would have it."""
    script = f'source "{install}/setup.bash" && "{sys.executable}" -c "$CODE"'
    environment = dict(os.environ, CODE=code)
    return subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=120, env=environment)


@colcon_test
def test_colcon_build_installs_what_ros2_run_finds(colcon_install):
    names = sorted(declared_executables())
    code = f"""
import os
from ament_index_python.packages import get_package_prefix, get_package_share_directory, get_packages_with_prefixes
prefix = get_package_prefix('tugwar_ros')
share = get_package_share_directory('tugwar_ros')
assert 'tugwar_ros' in get_packages_with_prefixes()
assert os.path.isfile(os.path.join(share, 'package.xml'))
assert os.path.isfile(os.path.join(share, 'config', 'motors', 'fig5.yaml'))
for name in {names!r}:
    path = os.path.join(prefix, 'lib', 'tugwar_ros', name)
    assert os.access(path, os.X_OK), path
print(prefix)
"""
    result = run_in_install(colcon_install, code)
    assert result.returncode == 0, result.stderr
    assert Path(result.stdout.strip()).resolve() == (colcon_install / "tugwar_ros").resolve()


@colcon_test
def test_colcon_installed_tugwar_runs_from_the_install(colcon_install):
    """`ros2 run tugwar_ros tugwar profile fig5 ...` is lib/tugwar_ros/tugwar with the install sourced."""
    code = """
import subprocess, sys
from ament_index_python.packages import get_package_prefix
exe = get_package_prefix('tugwar_ros') + '/lib/tugwar_ros/tugwar'
out = subprocess.run([exe, 'profile', 'fig5', '--frequencies', '2,7', '--model', 'decoupled'],
                     capture_output=True, text=True, timeout=60)
assert out.returncode == 0, out.stderr
print(out.stdout)
"""
    result = run_in_install(colcon_install, code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[0] == "frequency,fig5"
    # the install carries the package itself (this venv's editable install would shadow it here)
    installed = list((colcon_install / "tugwar_ros" / "lib").glob("python3*/site-packages/tugwar_ros/model/coupled.py"))
    assert installed, "colcon did not install the tugwar_ros package"


@colcon_test
def test_colcon_install_has_the_launch_files_and_what_they_name(colcon_install):
    """`ros2 launch tugwar_ros lab.launch.py|xml`: both files in share/tugwar_ros/launch/, and every
    executable and params file the XML names (test_launch.py: the Python file names the same) installed."""
    from test_launch import parse_xml_launch

    result = run_in_install(colcon_install, "from ament_index_python.packages import get_package_share_directory, "
                                            "get_package_prefix; print(get_package_share_directory('tugwar_ros')); "
                                            "print(get_package_prefix('tugwar_ros'))")
    assert result.returncode == 0, result.stderr
    share, prefix = (Path(line) for line in result.stdout.split())
    for name in ("lab.launch.py", "lab.launch.xml"):
        assert (share / "launch" / name).read_text() == (REPO / "launch" / name).read_text()
    launch = parse_xml_launch(share / "launch" / "lab.launch.xml", share=str(share))
    for executable, node in launch["nodes"].items():
        assert node["package"] == "tugwar_ros"
        assert os.access(prefix / "lib" / "tugwar_ros" / executable, os.X_OK), executable
        for params_file in node["params_files"]:
            assert Path(params_file).is_file(), params_file
    assert Path(launch["arguments"]["lab_file"]).is_file()


# one bad input per executable: each must start from the install (import all it needs) and refuse it
BAD_INPUT = {
    "recorder": ["--ros-args", "-p", "compression:=bogus"],
    "replay": ["/nonexistent/run.mcap"],
    "selector": ["--ros-args", "-p", "model:=magic"],
    "field_generator": ["--ros-args", "-p", "publish_rate:=0.0"],
    "swimmer_simulator": ["--ros-args", "-p", "max_step:=0.5"],
    "live_view": ["--ros-args", "-p", "port:=70000"],
    "tugwar": ["profile", "fig5", "--frequencies", "2", "--tolerance", "-1"],
}


@colcon_test
def test_every_installed_executable_starts_and_refuses_bad_input_in_one_line(colcon_install, domain_id):
    assert set(BAD_INPUT) == set(declared_executables())
    code = f"""
import json, subprocess
from ament_index_python.packages import get_package_prefix
prefix = get_package_prefix('tugwar_ros')
results = {{}}
for name, arguments in {BAD_INPUT!r}.items():
    out = subprocess.run([prefix + '/lib/tugwar_ros/' + name, *arguments], capture_output=True, text=True, timeout=90)
    results[name] = [out.returncode, out.stderr]
print(json.dumps(results))
"""
    environment = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    script = f'source "{colcon_install}/setup.bash" && "{sys.executable}" -c "$CODE"'
    result = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=600,
                            env=dict(environment, CODE=code))
    assert result.returncode == 0, result.stderr
    import json

    for name, (status, stderr) in json.loads(result.stdout.strip().splitlines()[-1]).items():
        lines = stderr.strip().splitlines()
        assert status == 2 and len(lines) == 1 and lines[0].startswith(f"{name}"), (name, status, stderr[-2000:])
