"""The planner's parts, each on its own (no ROS, no closed loop): its settings, the segments and
the learner feed, the table state, the settler and placement, the identification sweep, and the
two strategies behind one interface."""

import dataclasses
import math

import numpy as np
import pytest

from tugwar_ros.control import Mode, Planner, Settings, Strategy
from tugwar_ros.control.calibration import Measurements
from tugwar_ros.control.identification import Sweep
from tugwar_ros.control.learning import LearnerForm
from tugwar_ros.control.records import Level
from tugwar_ros.control.segments import LEARN_TRANSIENT, SEGMENT_LENGTH, LearnerFeed, Measured, SegmentCutter
from tugwar_ros.control.settler import SETTLE_EXTENSIONS, Placement, Settler
from tugwar_ros.control.strategies import STEERING, Sequential, Simultaneous, Steering
from tugwar_ros.control.table_state import AMPLITUDE_TOLERANCE, TableState
from tugwar_ros.control.tables import Decision
from tugwar_ros.errors import TugwarInputError
from tugwar_ros.fleets import lab_fleet_model
from tugwar_ros.io.lab_file import load_lab
from tugwar_ros.model import Model
from tugwar_ros.validation import Range

from conftest import REPO


@pytest.fixture(scope="module")
def lab():
    return load_lab(REPO / "config" / "lab.yaml")


def planner_at_rest(lab, **settings):
    """A planner on the shipped lab whose tables are built (autostart off: it only rests)."""
    planner = Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings(autostart=False, **settings))
    planner.step(lab.positions() @ lab.rotation_axis, 0.0, lab.reference_field)
    return planner


# settings ----------------------------------------------------------------------------------------
def test_every_setting_says_what_it_means_and_every_number_has_its_range():
    for item in dataclasses.fields(Settings):
        about = Settings.about(item.name)
        assert about.description, item.name
        if isinstance(item.default, bool):
            assert about.limits is None, item.name
        elif isinstance(item.default, int | float):
            assert isinstance(about.limits, Range) and about.limits.contains(item.default), item.name
            assert about.limits.integer is isinstance(item.default, int), item.name
    assert Settings.about("goal_tolerance").text() == "a motor within this distance of its goal is there, m"
    assert Settings.about("rest_frequency").text() == (
        "field frequency between moves, Hz; < 0: automatic (below every band, or 0)")


def test_choices_are_enums_taken_from_their_values():
    settings = Settings(strategy="sequential", model="mean-field")
    assert settings.strategy is Strategy.SEQUENTIAL and settings.model is Model.MEAN_FIELD
    assert Settings().strategy is Strategy.SIMULTANEOUS and Settings().model is Model.DECOUPLED
    assert dataclasses.replace(settings, model="coupled").model is Model.COUPLED
    assert LearnerForm.for_model(Model.MEAN_FIELD) is LearnerForm.MEAN_FIELD
    assert LearnerForm.for_model(Model.COUPLED) is LearnerForm.DECOUPLED
    with pytest.raises(TugwarInputError, match="^model = 'linear' is unknown; allowed: coupled, decoupled, mean-field$"):
        Settings(model="linear")
    with pytest.raises(TugwarInputError, match="^strategy = \\['a'\\] is unknown; allowed: sequential, simultaneous$"):
        Settings(strategy=["a"])


def test_a_whole_float_count_is_taken_as_an_integer_and_a_fraction_is_refused():
    assert type(Settings(max_passes=3.0).max_passes) is int
    with pytest.raises(TugwarInputError, match="^max_passes = 2.5 is not a whole number; allowed: 1 .. 100, whole$"):
        Settings(max_passes=2.5)


# segments and the learner feed --------------------------------------------------------------------
def test_a_held_command_is_measured_after_the_transient_in_segments_of_a_second():
    cutter, moving = SegmentCutter(), np.array([1e-6, -1e-6])  # m/s
    closed = []
    for k in range(48):  # 3 s at 16 Hz (stamps exact in binary) of one command
        now = k / 16
        measured = cutter.track(now, 5.0, moving * now)
        if measured is not None:
            closed.append((now, measured))
    start = math.ceil(LEARN_TRANSIENT * 16) / 16  # the first slot after the transient
    assert [now for now, _ in closed] == [start + SEGMENT_LENGTH, start + 2 * SEGMENT_LENGTH]
    for _, measured in closed:
        assert measured.frequency == 5.0 and measured.duration == SEGMENT_LENGTH
        np.testing.assert_allclose(measured.displacement, moving * SEGMENT_LENGTH)
    # a new command closes the open segment at once; one never measured (inside its transient) is no segment
    measured = cutter.track(3.0, -5.0, moving * 3.0)
    assert measured is not None and measured.duration == 3.0 - (start + 2 * SEGMENT_LENGTH)
    assert cutter.track(3.0625, 2.0, moving * 3.1) is None and cutter.segment.frequency == 2.0
    cutter.drop()
    assert cutter.segment is None


def test_the_feed_renews_its_learner_for_another_form_and_files_what_it_measured(lab):
    planner = planner_at_rest(lab)
    feed = planner.feed
    assert feed.configure(dataclasses.replace(planner.settings, position_noise=1e-6)) is False
    assert feed.learner.position_noise == 1e-6
    feed.record(Measured(5.0, 1.0, np.array([1e-6, 0.0, -1e-6])), planner.tables)
    assert feed.measurements.count == 1 and feed.learner.count == 1
    assert feed.configure(dataclasses.replace(planner.settings, model="mean-field")) is True
    assert feed.learner.form is LearnerForm.MEAN_FIELD and feed.learner.count == 0 and not feed.fed
    with pytest.raises(TugwarInputError, match="measurements of 2 motors; the fleet has 3"):
        feed.load(Measurements(2))
    empty = LearnerFeed(planner.fleet, planner.coefficients, Settings())
    assert empty.fed and empty.fit(0.0, []) is False  # nothing to fit


# the table state ---------------------------------------------------------------------------------
def test_the_tables_serve_amplitudes_within_their_tolerance_and_start_from_the_design(lab):
    planner = planner_at_rest(lab, learn=False, robustness=0.0)
    tables = planner.tables
    amplitude = lab.reference_field
    assert tables.serves(amplitude * (1 + 0.9 * AMPLITUDE_TOLERANCE))
    assert not tables.serves(amplitude * (1 + 1.1 * AMPLITUDE_TOLERANCE))
    np.testing.assert_array_equal(tables.learned.velocity, tables.model.velocity)  # learn off: the design
    assert tables.rest_index == int(np.argmin(np.abs(tables.robust.frequencies - tables.rest)))
    assert tables.columns.size > 0 and tables.coupling is None
    tables.clear()
    assert not tables.built and not tables.serves(amplitude)
    assert not TableState().built


# the settler and placement -----------------------------------------------------------------------
def test_a_rest_is_over_once_the_motors_stopped_or_after_its_extensions():
    settings = Settings(settle_time=0.5, position_noise=0.2e-6)
    settler = Settler()
    settler.start(10.0)
    drifting = np.array([0.0, 0.0])
    for k in range(1, 11):  # 0.5 s of samples, drifting 1 um/s
        settler.add(10.0 + 0.05 * k, drifting + 1e-6 * 0.05 * k)
    assert not settler.at_rest(10.4, settings)  # before settle_time
    assert not settler.at_rest(10.5, settings)  # still drifting
    assert settler.at_rest(10.0 + SETTLE_EXTENSIONS * 0.5, settings)  # the extensions are used up
    still = Settler()
    still.start(10.0)
    for k in range(1, 11):
        still.add(10.0 + 0.05 * k, drifting)
    assert still.at_rest(10.5, settings)
    error, uncertainty = still.settled_error(10.5, np.array([1e-6, 0.0]), drifting, settings)
    np.testing.assert_allclose(error, [1e-6, 0.0])
    np.testing.assert_allclose(uncertainty, 0.0)
    alone = Settler()
    alone.start(10.0)
    _, uncertainty = alone.settled_error(10.5, np.zeros(2), drifting, settings)  # no samples: the noise says
    np.testing.assert_allclose(uncertainty, 3 * settings.position_noise)


def test_a_motor_still_moving_restarts_the_rest_until_the_extensions_are_used_up():
    settings = Settings(settle_time=0.5, position_noise=0.1e-6, goal_tolerance=2e-6)
    settler = Settler()
    settler.start(0.0)
    assert not settler.still_moving(0.1, 1e-6, 2e-6, settings)  # the first error: nothing to compare yet
    assert settler.still_moving(0.2, 2e-6, 2e-6, settings) and settler.since == 0.2
    assert not settler.still_moving(0.3, 2e-6, 2e-6, settings) and settler.since == 0.2  # stopped
    assert not settler.still_moving(2.1, 4e-6, 2e-6, settings)  # beyond SETTLE_EXTENSIONS settle times


def test_placement_keeps_when_each_motor_entered_its_tolerance():
    placement = Placement(2)
    placement.update(1.0, np.array([0.5e-6, 3e-6]), 0.0, 2e-6)
    placement.update(2.0, np.array([0.4e-6, 1e-6]), 0.5e-6, 2e-6)
    assert placement.reached.tolist() == [True, True] and placement.reached_time.tolist() == [1.0, 2.0]
    placement.update(3.0, np.array([0.4e-6, 1e-6]), 1.5e-6, 2e-6)  # less sure: motor 1 is out again
    assert placement.reached.tolist() == [True, False]
    assert placement.reached_time[0] == 1.0 and math.isnan(placement.reached_time[1])


# the identification sweep ------------------------------------------------------------------------
def test_the_sweep_dwells_at_each_frequency_both_ways_in_turn(lab):
    planner = planner_at_rest(lab)
    table = planner.tables.model
    sweep = Sweep(table, planner.tables.columns, Settings(identify_dwell=0.5, identify_points=4), 2.0)
    assert len(sweep.dwells) == 8 and [end for _, end in sweep.dwells] == pytest.approx(2.0 + 0.5 * np.arange(1, 9))
    for (forward, _), (backward, _) in zip(sweep.dwells[::2], sweep.dwells[1::2]):
        assert table.frequencies[forward] > 0 and table.frequencies[backward] == -table.frequencies[forward]
    assert sweep.description.startswith("identification sweep: 8 dwells of 0.5 s at +")
    first = sweep.dwells[0][0]
    assert sweep.column(2.1) == first and sweep.column(2.5) == sweep.dwells[0][0] != first
    assert sweep.column(6.0) is None and sweep.dwells == []


# the strategies ----------------------------------------------------------------------------------
def test_each_strategy_is_a_steering_and_the_planner_takes_the_settings_one(lab):
    assert set(STEERING) == set(Strategy) and all(issubclass(kind, Steering) for kind in STEERING.values())
    planner = planner_at_rest(lab)
    assert isinstance(planner.steering, Simultaneous)
    planner.set_settings(dataclasses.replace(planner.settings, strategy="sequential"))
    assert isinstance(planner.steering, Sequential) and planner.strategy is Strategy.SEQUENTIAL


def test_the_next_motor_is_the_next_one_out_of_tolerance_that_can_be_placed(lab):
    steering = Sequential(planner_at_rest(lab, strategy="sequential"))
    error = np.array([5e-6, 0.1e-6, -5e-6])
    assert steering.next_motor(error, 0) == 0 and steering.next_motor(error, 1) == 2
    assert steering.next_motor(error, 3) == 0  # wrapped around: a new pass (row < start)
    steering.unplaceable[0] = "cannot move"
    assert steering.next_motor(error, 3) == 2 and steering.next_motor(np.zeros(3), 0) is None
    steering.unplaceable[2] = "cannot move"
    assert steering.next_motor(error, 0) is None


def test_the_simultaneous_plan_reuses_its_basis_only_on_the_table_it_was_solved_for(lab):
    planner = planner_at_rest(lab)
    steering = planner.steering
    error = np.array([10e-6, -5e-6, 8e-6])
    first = steering.plan(error)
    assert first.exact and steering.basis is not None and steering.basis[0] is planner.tables.learned
    again = steering.plan(1.1 * error)  # the same basis stays optimal for a nearby right-hand side
    np.testing.assert_array_equal(again.columns, first.columns)
    np.testing.assert_allclose(again.times, 1.1 * first.times, rtol=1e-9)
    planner.relearn()  # a new learned table: the basis is not trusted on it
    assert steering.basis[0] is not planner.tables.learned
    steering.plan(error)
    assert steering.basis[0] is planner.tables.learned


def test_a_new_steering_plugs_into_the_mode_machine(lab):
    """The interface a steering in space extends: here one that holds a fixed frequency until its
    motor 0 is within tolerance, then hands the rest to the machine's settle and finish."""

    class Hold(Steering):
        def reset(self):
            self.steps = 0

        def selected(self, mode):
            return (0,) if mode is Mode.MOVING else ()

        def step(self, error, log):
            self.steps += 1
            if self.machine.mode is Mode.SETTLING:
                self.machine.finish_if_placed(error, np.zeros_like(error), log)
                return None
            if self.steps >= 3:
                self.machine.settle()
                return None
            return Decision(7.5, 1e-6, math.inf, 0.0)

    planner = Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings(learn=False))
    planner.steering = Hold(planner)
    goals = planner.goals
    first = planner.step(goals, 0.0, lab.reference_field)  # at the goals: settle, and the steering finishes
    assert first.mode is Mode.HOLDING and (Level.INFO, "every motor is at its goal already") in first.log
    start = goals - 10e-6
    planner.set_goals(goals)
    steps = [planner.step(start, 1.0 + 0.05 * k, lab.reference_field) for k in range(4)]
    assert [(step.frequency, step.mode, step.selected) for step in steps[:2]] == [(7.5, Mode.MOVING, (0,))] * 2
    assert steps[2].mode is Mode.SETTLING and steps[2].frequency == planner.rest
    assert all(level in Level for step in steps for level, _ in step.log)


def test_the_closed_loop_copies_the_nodes_step_and_slew_rate():
    pytest.importorskip("rclpy")
    from tugwar_ros.control.simulation import NODE_DEFAULTS
    from tugwar_ros.nodes import field_generator, swimmer_simulator

    assert NODE_DEFAULTS.step == next(s.default for s in swimmer_simulator.SPECS if s.name == "max_step")
    assert NODE_DEFAULTS.slew_rate == next(s.default for s in field_generator.SPECS if s.name == "max_slew_rate")
