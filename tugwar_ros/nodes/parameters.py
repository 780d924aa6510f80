"""Shared node plumbing: declared parameters with descriptions and ranges, run-time validation,
and params-file loading for in-process nodes (a node's ``main`` is
:func:`tugwar_ros.nodes.runtime.run_node`).

Every parameter is a :class:`Spec`; :func:`declare` declares them with a ParameterDescriptor
(description with the SI unit, FloatingPointRange / IntegerRange), and :func:`validator` builds the
``add_on_set_parameters_callback`` that rejects a bad value with a reason (NaN, out of range, a
string outside its choices, a malformed vector, or a node-specific check).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.validation import Range, problem_line


@dataclass(frozen=True)
class Spec:
    """One ROS parameter: name, default, description (with unit) and allowed values.

    ``low``/``high`` bound numbers (inclusive: :attr:`range`, checked by
    :class:`~tugwar_ros.validation.Range`); ``choices`` bound strings; ``vector_length`` makes a
    double array of that length, finite, its largest component 1e-100 .. 1e100 in size (a norm that
    neither underflows nor overflows); ``nonempty`` refuses ''; ``frame`` takes a tf2 frame id only
    (non-empty, no leading '/', no white space: tf2 refuses such names); ``constraint``
    says in words what a node-specific check allows (``ros2 param describe``'s additional_constraints).
    """

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    vector_length: int = 0
    read_only: bool = False
    nonempty: bool = False
    frame: bool = False
    constraint: str = ""

    @property
    def range(self) -> Range | None:
        """The allowed interval of a number (an int or float default with ``low``/``high``), else None."""
        numeric = isinstance(self.default, int | float) and not isinstance(self.default, bool)
        return Range(self.low, self.high) if numeric and self.low is not None else None

    def allowed(self) -> str:
        """What values are allowed, in words: the docs' "allowed" column and additional_constraints."""
        if self.constraint:
            return self.constraint
        if self.vector_length:
            return f"{self.vector_length} numbers, the largest 1e-100 .. 1e100 in size"
        if self.choices:
            return f"one of {', '.join(self.choices)}"
        if isinstance(self.default, bool):
            return "true or false"
        if self.range is not None and isinstance(self.default, int):
            return f"{int(self.low)} .. {int(self.high)}"  # in full: Range's :g would round 2**30
        if self.range is not None:
            return self.range.allowed()
        if self.frame:
            return "a frame id: non-empty, no leading '/', no white space"
        if isinstance(self.default, str):
            return "a non-empty string" if self.nonempty else "a string"
        return "any"

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                         additional_constraints=self.allowed())
        if self.range is not None and isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=0)]
        elif self.range is not None:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(self.low), to_value=float(self.high), step=0.0)]
        return descriptor

    def problem(self, value) -> str | None:
        """Why ``value`` is not allowed, or None."""
        if self.vector_length:
            values = list(value) if isinstance(value, (list, tuple)) or hasattr(value, "__len__") else None
            if (values is None or len(values) != self.vector_length
                    or not all(isinstance(v, float) and math.isfinite(v) for v in values)):
                return f"{self.name} = {value!r}: allowed: {self.vector_length} finite numbers"
            largest = max(abs(v) for v in values)
            # a direction is normalised by its norm, whose square must neither underflow nor overflow
            if not 1e-100 <= largest <= 1e100:
                return f"{self.name} = {list(values)!r}: allowed: {self.allowed()}"
            return None
        if self.range is not None:
            why = self.range.problem(value)
            if why:
                return problem_line("", self.name, value, why, self.allowed())
        if self.choices and value not in self.choices:
            return f"{self.name} = {value!r} is not allowed; allowed: {', '.join(self.choices)}"
        if (self.nonempty or self.frame) and not value:
            return f"{self.name} = {value!r} is empty; allowed: {self.allowed()}"
        if self.frame and (value.startswith("/") or any(character.isspace() for character in value)):
            return f"{self.name} = {value!r} is not a frame id tf2 takes; allowed: {self.allowed()}"
        return None


def declare(node, specs: Sequence[Spec]) -> None:
    """Declare every parameter; a bad override (params file, -p, parameter_overrides) raises one line."""
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterUninitializedException,
    )

    for spec in specs:
        try:
            node.declare_parameter(spec.name, spec.default, spec.descriptor())
            value = node.get_parameter(spec.name).value
        except ParameterUninitializedException:  # an override with no value (`-p name:=[]`, `name: null`)
            raise TugwarInputError(f"{node.get_name()}: parameter {spec.name}: no value given; allowed: "
                                   f"{spec.allowed()}, e.g. {spec.default!r}") from None
        except InvalidParameterTypeException as error:
            kind = type(spec.default).__name__ if not spec.vector_length else "list of floats"
            raise TugwarInputError(f"{node.get_name()}: parameter {spec.name}: wrong type ({error}); "
                                   f"allowed: {kind}, e.g. {spec.default!r}") from None
        except InvalidParameterValueException as error:
            raise TugwarInputError(f"{node.get_name()}: parameter {spec.name}: {error}".replace("\n", " ")) from None
        problem = spec.problem(value)
        if problem:
            raise TugwarInputError(f"{node.get_name()}: parameter {problem}")


def values(node, specs: Sequence[Spec]) -> dict:
    """Current values of ``specs``, vectors as lists of float."""
    result = {}
    for spec in specs:
        value = node.get_parameter(spec.name).value
        result[spec.name] = [float(v) for v in value] if spec.vector_length else value
    return result


# ROS's own parameters a lab node takes at start only.  ``use_sim_time`` switches the node's clock
# between sim and wall time: a peer flipping it at run time makes the selector judge a pose stamped
# 1e9 s (sim) against wall time, and every time limit against the wrong clock.  (rclpy's other own
# parameter, start_type_description_service, is read-only already.)
START_ONLY = frozenset({"use_sim_time"})


def start_only_problem(parameters) -> str | None:
    """Why setting ``parameters`` at run time is refused (one of ``START_ONLY``), or None."""
    for parameter in parameters:
        if parameter.name in START_ONLY:
            return (f"{parameter.name} is set at start only (-p {parameter.name}:=..., a params file, the launch "
                    "argument); allowed at run time: the node's other parameters")
    return None


def guard_start_only(node) -> None:
    """Refuse ``START_ONLY`` parameters at run time on a node without a :func:`validator`.

    The callback runs before rclpy's time source's (rclpy calls the newest first), so a refused
    ``use_sim_time`` never reaches the clock."""
    def callback(parameters) -> SetParametersResult:
        problem = start_only_problem(parameters)
        return SetParametersResult(successful=problem is None, reason=problem or "")

    node.add_on_set_parameters_callback(callback)


def validator(specs: Sequence[Spec], check: Callable[[dict], str | None] | None = None):
    """An on-set-parameters callback: ``START_ONLY`` refused, each Spec's rule, then
    ``check(new_values)`` across parameters.

    ``check`` receives only the parameters being set (name -> value) and returns a reason or None.
    """
    by_name = {spec.name: spec for spec in specs}

    def callback(parameters) -> SetParametersResult:
        problem = start_only_problem(parameters)
        if problem:
            return SetParametersResult(successful=False, reason=problem)
        changed = {}
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            problem = spec.problem(parameter.value)
            if problem:
                return SetParametersResult(successful=False, reason=problem)
            changed[parameter.name] = parameter.value
        if check is not None and changed:
            problem = check(changed)
            if problem:
                return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    return callback


ROS_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})  # every rclpy node's own


def parameters_from_file(path, node_name: str, declared: Iterable[str] | None = None) -> list:
    """rclpy Parameters for ``node_name`` from a ROS params file (``node:``, ``/**/node:`` or ``/**:``
    sections; ``/**/node`` applies to the node in any namespace, as the shipped files key it).

    This is how the in-process ``tugwar lab`` uses the same params files as ``--params-file``.
    With ``declared`` (the node's parameter names), a name in the node's own section that the node
    does not declare is one line, with the nearest declared name: ROS would ignore a misspelt
    ``goal_tolerence`` and run on the default.  Names under ``/**`` are meant for many nodes and are
    not checked.
    """
    from tugwar_ros.io.motor_file import read_yaml

    data = read_yaml(path, "params file") or {}
    if not isinstance(data, dict):
        raise TugwarInputError(f"{path}: a params file must be a mapping of node names to ros__parameters")
    merged = {}
    for key in ("/**", f"/**/{node_name}", node_name, f"/{node_name}"):
        section = data.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters", {}), dict):
            raise TugwarInputError(f"{path}: section '{key}' must hold a 'ros__parameters' mapping")
        values = section.get("ros__parameters", {})
        if declared is not None and key != "/**":
            known = set(declared) | ROS_PARAMETERS
            unknown = sorted(str(name) for name in values if str(name) not in known and not str(name).startswith(
                "qos_overrides."))
            if unknown:
                import difflib

                near = difflib.get_close_matches(unknown[0], sorted(known), n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                raise TugwarInputError(f"{path}: {node_name}: unknown parameter '{unknown[0][:80]}'{hint}; allowed: "
                                       f"the node's parameters, {', '.join(sorted(declared))}")
        merged.update(values)
    return overrides(merged, f"{path}: {node_name}")


def overrides(mapping: dict, source: str = "parameter overrides") -> list:
    """rclpy Parameters from ``name -> value``; a value no ROS parameter type holds (a mapping, a
    list of mixed types) is refused in one line naming ``source``."""
    from rclpy.parameter import Parameter

    result = []
    for name, value in mapping.items():
        try:
            result.append(Parameter(str(name), value=value))
        except (TypeError, ValueError):
            raise TugwarInputError(f"{source}: parameter {name} = {value!r} is not a ROS parameter value; allowed: "
                                   "a bool, integer, float, string, or a list of one of these types") from None
    return result


def topic_name_problem(name: str) -> str | None:
    """Why ROS refuses ``name`` as a topic name (the first line of rclpy's reason), or None."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name

    try:
        validate_topic_name(name)
    except InvalidTopicNameException as error:
        return str(error).splitlines()[0].rstrip(":")
    return None

