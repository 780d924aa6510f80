"""The launch files. `launch` cannot be installed from PyPI, so they are not run here: the XML file is
parsed, its arguments and parameters checked against the nodes' specs (test_install.py checks its
executables and params files against a colcon install), and the Python file, run against a small
fake of the launch API that records what it is given, must describe the same launch."""

import ast
import sys
import types
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest
import yaml

from conftest import REPO

LAUNCH = REPO / "launch"
SHARE = "<share>"  # $(find-pkg-share tugwar_ros) / get_package_share_directory('tugwar_ros')
ARGUMENTS = {"lab_file", "use_sim_time", "time_scale", "record", "model", "strategy"}


def parse_xml_launch(path: Path = LAUNCH / "lab.launch.xml", share: str = SHARE) -> dict:
    """{"arguments": {name: default}, "nodes": {exec: {...}}} of a launch XML file."""
    root = ElementTree.parse(path).getroot()
    assert root.tag == "launch"

    def text(value: str) -> str:
        return value.replace("$(find-pkg-share tugwar_ros)", share)

    arguments = {arg.get("name"): text(arg.get("default")) for arg in root.findall("arg")}
    nodes = {}
    for node in root.findall("node"):
        params = node.findall("param")
        nodes[node.get("exec")] = {
            "package": node.get("pkg"), "name": node.get("name"), "output": node.get("output"),
            "condition": node.get("if"),
            "params_files": [text(p.get("from")) for p in params if p.get("from")],
            "parameters": {p.get("name"): text(p.get("value")) for p in params if p.get("name")}}
    return {"arguments": arguments, "nodes": nodes}


class LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def __repr__(self):
        return f"$(var {self.name})"


class Recorded:
    """Any launch action: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def fake_launch_modules(share: str) -> dict:
    modules = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.conditions", "launch.substitutions", "launch_ros",
        "launch_ros.actions", "ament_index_python", "ament_index_python.packages")}
    modules["launch"].LaunchDescription = Recorded
    modules["launch.actions"].DeclareLaunchArgument = Recorded
    modules["launch.conditions"].IfCondition = Recorded
    modules["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    modules["launch_ros.actions"].Node = Recorded
    modules["ament_index_python.packages"].get_package_share_directory = (
        lambda package: share if package == "tugwar_ros" else pytest.fail(f"share of {package}?"))
    return modules


def run_python_launch(monkeypatch, path: Path = LAUNCH / "lab.launch.py", share: str = SHARE) -> dict:
    """The Python launch file's description, in the form :func:`parse_xml_launch` gives."""
    for name, module in fake_launch_modules(share).items():
        monkeypatch.setitem(sys.modules, name, module)
    namespace = {"__file__": str(path), "__name__": "lab_launch"}
    exec(compile(path.read_text(), str(path), "exec"), namespace)
    description = namespace["generate_launch_description"]()
    (entities,) = description.args
    arguments, nodes = {}, {}
    for entity in entities:
        if "default_value" in entity.kwargs:
            arguments[entity.args[0]] = entity.kwargs["default_value"]
            continue
        kwargs = entity.kwargs
        files = [p for p in kwargs["parameters"] if isinstance(p, str)]
        overrides = {}
        for mapping in (p for p in kwargs["parameters"] if isinstance(p, dict)):
            overrides.update({name: repr(value) if isinstance(value, LaunchConfiguration) else value
                              for name, value in mapping.items()})
        condition = kwargs.get("condition")
        nodes[kwargs["executable"]] = {
            "package": kwargs["package"], "name": kwargs["name"], "output": kwargs["output"],
            "condition": repr(condition.args[0]) if condition is not None else None,
            "params_files": files, "parameters": overrides}
    return {"arguments": arguments, "nodes": nodes}


def test_xml_launch_has_the_lab_and_its_arguments():
    launch = parse_xml_launch()
    assert ARGUMENTS <= set(launch["arguments"])
    assert set(launch["nodes"]) == {"field_generator", "swimmer_simulator", "selector", "recorder"}
    assert launch["nodes"]["recorder"]["condition"] == "$(var record)"
    for executable in ("field_generator", "swimmer_simulator", "selector"):
        node = launch["nodes"][executable]
        assert node["package"] == "tugwar_ros" and node["name"] == executable and node["condition"] is None
        assert node["params_files"] == [f"{SHARE}/config/{executable}_params.yaml"]
        assert node["parameters"]["use_sim_time"] == "$(var use_sim_time)"
    assert launch["nodes"]["selector"]["parameters"]["model"] == "$(var model)"
    assert launch["nodes"]["selector"]["parameters"]["strategy"] == "$(var strategy)"
    for name in ("calibration_file", "save_calibration"):
        assert launch["nodes"]["selector"]["parameters"][name] == f"$(var {name})" and launch["arguments"][name] == ""
    assert launch["arguments"]["lab_file"] == f"{SHARE}/config/lab.yaml"


def test_python_launch_mirrors_the_xml(monkeypatch):
    assert run_python_launch(monkeypatch) == parse_xml_launch()


def test_the_mirror_check_sees_a_difference(monkeypatch, tmp_path):
    changed = tmp_path / "lab.launch.py"
    changed.write_text((LAUNCH / "lab.launch.py").read_text().replace('default_value="10.0"', 'default_value="20.0"'))
    assert run_python_launch(monkeypatch, changed) != parse_xml_launch()


def test_launch_parameters_are_declared_and_their_defaults_allowed():
    from tugwar_ros.nodes import field_generator, selector, swimmer_simulator

    specs = {"field_generator": field_generator.SPECS, "swimmer_simulator": swimmer_simulator.SPECS,
             "selector": selector.SPECS}
    launch = parse_xml_launch(share=str(REPO))
    for executable, node_specs in specs.items():
        by_name = {spec.name: spec for spec in node_specs}
        parameters = launch["nodes"][executable]["parameters"]
        unknown = set(parameters) - set(by_name) - {"use_sim_time"}
        assert not unknown, f"{executable}: undeclared {sorted(unknown)}"
        for name, value in parameters.items():
            if name not in by_name:
                continue
            argument = value.startswith("$(var ")
            if argument:
                value = launch["arguments"][value[len("$(var "):-1]]
            # launch_ros reads a parameter's text as YAML, like `-p name:=value`; an empty text is the
            # empty string (evaluate_parameters quotes it first: ros2/launch_ros#300, in Jazzy)
            parsed = yaml.safe_load(value or "''")
            spec = by_name[name]
            assert type(parsed) is type(spec.default), f"{executable}.{name} = {value!r}"
            assert spec.problem(parsed) is None, spec.problem(parsed)
            if argument and name in ("strategy", "model"):  # a launch runs the lab `tugwar lab` runs
                assert parsed == spec.default, f"{executable}.{name}: launch default {parsed!r}, node {spec.default!r}"
    assert Path(launch["arguments"]["lab_file"]).is_file()
    from tugwar_ros.nodes.composition import lab_clock_rate

    # the default clock_rate is what `tugwar lab` uses at the default time_scale
    assert float(launch["arguments"]["clock_rate"]) == lab_clock_rate(float(launch["arguments"]["time_scale"]))


def test_python_launch_is_plain_python():
    tree = ast.parse((LAUNCH / "lab.launch.py").read_text())
    functions = [node.name for node in tree.body if isinstance(node, ast.FunctionDef)]
    assert functions == ["generate_launch_description"]
