"""The control policy without ROS: the planner fed pose sequences (the closed loop of
tugwar_ros.control.simulation: fleet physics, camera, planner), its completion rule, its LP and
what it learns.  Seeded; assertions on stamps, modes and counts."""

import dataclasses
import math
import re

import numpy as np
import pytest

from tugwar_ros.control import FleetModel, Mode, Planner, Settings
from tugwar_ros.control.learning import FleetLearner
from tugwar_ros.control.lp import dwell_times, independence_problems, square_solve
from tugwar_ros.errors import TugwarInputError
from tugwar_ros.fleets import lab_fleet_model
from tugwar_ros.io.lab_file import lab_from_mapping, load_lab
from tugwar_ros.model import motor_coefficients
from tugwar_ros.model.analytic import mean_rotation_rate
from tugwar_ros.model.camera import CameraSpec
from tugwar_ros.model.fleet import Fleet

from conftest import MOTORS, REPO, SHIPPED_CAMERA, closed_loop

CAMERA = CameraSpec(**SHIPPED_CAMERA)


@pytest.mark.parametrize("strategy", ["simultaneous", "sequential"])
def test_three_motors_reach_their_goals_by_the_truth_through_a_camera(strategy):
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner, result = closed_loop(lab, Settings(strategy=strategy))
    assert result.mode is Mode.HOLDING and math.isfinite(result.end_time) and result.end_time < 120
    goals = lab.goals() @ lab.rotation_axis
    assert np.all(np.abs(result.final_truth - goals) <= planner.settings.goal_tolerance)
    assert planner.reached.all() and np.all(planner.reached_time <= result.end_time)
    # the planner saw only the camera: its inputs differ from the truth by the camera's noise and delay
    measured, truth = np.array(result.measured), np.array(result.truth)
    assert 0 < np.median(np.abs(measured - truth)) < 2e-6
    assert len(result.stamps) == len(set(np.floor(np.array(result.stamps) * 20 + 1e-6)))  # one decision a slot


def twins_lab(tmp_path=None):
    fleet = [{"name": name, "motor": str(MOTORS / "lab_mid.yaml"), "position": [x, 0.0, 0.0],
              "goal": [x, 0.0, goal]} for name, x, goal in (("a", 0.0, 1e-5), ("b", 2e-5, -1e-5))]
    return lab_from_mapping({"length_scale": 1e-6, "characteristic_frequency": 2 * math.pi, "reference_field": 0.005,
                             "fleet": fleet}, "twins")


@pytest.mark.parametrize("strategy", ["simultaneous", "sequential"])
def test_identical_motors_to_different_goals_fail_naming_both(strategy):
    lab = twins_lab()
    planner, result = closed_loop(lab, Settings(strategy=strategy), duration=120.0)
    texts = [text for _, _, text in result.log]
    assert any("cannot place independently: 'a' moves in proportion to 'b'" in text for text in texts)
    assert result.mode is Mode.FAILED and planner.failure is not None
    reason, rows = planner.failure
    assert rows == (0, 1) and reason
    assert not planner.reached.any()
    assert result.modes.count(Mode.HOLDING) == 0  # never claimed


def test_placed_only_when_every_motor_is_within_tolerance():
    """A tolerance below the camera's reach cannot be met: the planner gives up, it does not say placed."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner, result = closed_loop(lab, Settings(goal_tolerance=1e-8, max_corrections=2), duration=200.0)
    assert result.mode is Mode.FAILED
    assert "corrections" in planner.failure[0] and len(planner.failure[1]) >= 1
    assert Mode.HOLDING not in result.modes


def test_time_limit_fails_naming_the_motors_still_out():
    """Out of time is failed, not placed: the reason says which limit, and the motors out of tolerance are named."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner, result = closed_loop(lab, Settings(time_limit=5.0), duration=30.0)
    assert result.mode is Mode.FAILED and Mode.HOLDING not in result.modes
    reason, rows = planner.failure
    assert reason == "time_limit 5 s reached" and len(rows) >= 1
    assert result.stamps[result.modes.index(Mode.FAILED)] == pytest.approx(5.0 + planner.started, abs=0.11)


@pytest.mark.slow
def test_sequential_gives_up_after_max_passes():
    """A tolerance below the camera's reach, no corrections: the sequential strategy moves each motor
    once a pass, and after ``max_passes`` passes it fails with every motor named."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner, result = closed_loop(lab, Settings(strategy="sequential", goal_tolerance=1e-8, max_corrections=0,
                                                max_passes=1), duration=600.0)
    assert result.mode is Mode.FAILED and Mode.HOLDING not in result.modes
    assert planner.failure == ("gave up after 1 passes", (0, 1, 2))
    assert planner.passes == 2


def test_the_re_locking_kick_is_said_at_start_where_it_exceeds_the_tolerance():
    """lab_low's largest kick when a move stops is R |A_j| pi = 1.87 um: said under a 1.5 um
    tolerance, not under the default 2 um."""
    lab = load_lab(REPO / "config" / "lab.yaml")

    def warnings(settings):
        log = []
        Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, settings).ensure_table(lab.reference_field, log)
        return [text for level, text in log if level == "warning" and "kicked" in text]

    assert warnings(Settings(goal_tolerance=1.5e-6)) == [
        "'low' can be kicked up to 1.87 um (R |A_j| pi) when a move stops, more than goal_tolerance 1.5 um: "
        "expect corrections, maybe no placement"]
    assert warnings(Settings()) == []


def test_the_automatic_rest_is_half_the_lowest_step_out_where_every_motor_is_still():
    """tables.rest_frequency: the balanced lab rests at half its lowest step-out frequency; a fleet
    that moves there (an unbalanced motor, Sigma A != 0) rests at 0 Hz instead."""
    from tugwar_ros.control.tables import rest_frequency, with_velocity

    lab = load_lab(REPO / "config" / "lab.yaml")
    planner = Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings())
    planner.ensure_table(lab.reference_field, [])
    table = planner.model_table
    lowest = float(np.nanmin(table.critical_frequencies))
    rest = rest_frequency(table)
    assert rest == pytest.approx(0.5 * lowest, abs=table.frequencies[1] - table.frequencies[0])
    assert planner.rest == rest
    creeping = table.velocity.copy()
    creeping[0] += 0.01 * np.abs(table.velocity).max() * np.sign(table.frequencies)  # U(-f) = -U(f) kept
    assert rest_frequency(with_velocity(table, creeping)) == 0.0


def test_narrow_bands_and_missing_bands_are_reported_at_start():
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner = Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis,
                      Settings(strategy="sequential", robustness=0.3))
    log = []
    planner.ensure_table(lab.reference_field, log)
    warnings = [text for level, text in log if level == "warning"]
    assert any("'mid' band" in text and "narrower than the robustness window" in text for text in warnings)


def test_a_rest_frequency_that_moves_motors_is_refused_or_said_at_start():
    """Above max_frequency it is refused (it was silently clamped into the top band); below it, a
    rest the table says moves motors is named at start with the speeds."""
    with pytest.raises(TugwarInputError, match="rest_frequency = 500 Hz is above max_frequency 15 Hz; allowed: < 0"):
        Settings(rest_frequency=500.0, max_frequency=15.0)
    lab = load_lab(REPO / "config" / "lab.yaml")
    log = []
    Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings(rest_frequency=12.0)).ensure_table(
        lab.reference_field, log)
    assert any(level == "warning" and text.startswith("rest_frequency 12 Hz moves 'high'") for level, text in log)
    log = []
    Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings()).ensure_table(lab.reference_field, log)
    assert not any("rest_frequency" in text for _, text in log)  # the automatic rest is below every band


@pytest.mark.parametrize("strategy", ["simultaneous", "sequential"])
def test_a_field_too_weak_to_move_any_motor_fails_in_words(strategy):
    """At 1e-20 T no frequency moves anything (the table is all zeros): the planner fails, naming why,
    instead of handing HiGHS an empty problem."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner = Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings(strategy=strategy))
    positions = lab.positions() @ lab.rotation_axis
    steps = [planner.step(positions, 0.05 * k + 0.05, 1e-20) for k in range(40)]
    assert steps[-1].mode is Mode.FAILED and steps[-1].frequency == planner.rest
    texts = [text for step in steps for _, text in step.log]
    assert any("too weak" in text for text in texts)
    if strategy == "simultaneous":
        assert any("no frequency up to max_frequency 15 Hz moves any motor at 1e-20 T" in text for text in texts)
    assert dwell_times(np.zeros((3, 5)), np.ones(3), np.zeros(0, dtype=int)).exact is False


def test_an_oversize_table_is_refused_in_one_line():
    lab = load_lab(REPO / "config" / "lab.yaml")
    with pytest.raises(TugwarInputError, match=r"frequency_resolution 0.0001 Hz.*allowed"):
        Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis,
                Settings(max_frequency=1000.0, frequency_resolution=1e-4))
    with pytest.raises(TugwarInputError, match="strategy = 'magic' is unknown; allowed: sequential, simultaneous"):
        Settings(strategy="magic")


def test_dwell_times_are_the_minimum_time_schedule():
    velocity = np.array([[1.0, 2.0, -1.0, 0.5], [1.0, -1.0, 1.0, 2.0]]) * 1e-6  # m/s
    target = np.array([3.0, 2.0]) * 1e-6
    plan = dwell_times(velocity, target)
    assert plan.exact and np.all(plan.times >= 0)
    np.testing.assert_allclose(velocity[:, plan.columns] @ plan.times, target, atol=1e-12)
    # brute force over every pair of columns (an LP optimum lies on a vertex: M columns)
    best = math.inf
    for i in range(4):
        for j in range(i + 1, 4):
            try:
                times = np.linalg.solve(velocity[:, [i, j]], target)
            except np.linalg.LinAlgError:
                continue
            if np.all(times >= -1e-12):
                best = min(best, times.sum())
    assert plan.total_time == pytest.approx(best, rel=1e-6)
    # one column only: no exact schedule, the best least-squares placement and its residual
    plan = dwell_times(velocity[:, :1], target)
    assert not plan.exact and np.abs(plan.residual).max() > 0


def test_a_band_frees_the_motors_already_within_it():
    """dwell_times(band=): a motor within the band only has to stay within it; the others land."""
    velocity = np.array([[1.0, 0.0, 0.0], [0.2, 1.0, -1.0]]) * 1e-6  # m/s
    target = np.array([3.0, 0.1]) * 1e-6  # m: motor 1 is within 0.5 um of its goal
    exact = dwell_times(velocity, target)
    assert exact.exact and exact.total_time == pytest.approx(3.5) and exact.columns.size == 2
    plan = dwell_times(velocity, target, band=0.5e-6)
    assert plan.exact and plan.total_time == pytest.approx(3.0) and plan.columns.tolist() == [0]
    moved = velocity[:, plan.columns] @ plan.times
    assert moved[0] == pytest.approx(target[0], abs=1e-12)  # outside the band: exact
    assert abs(target[1] - moved[1]) <= 0.5e-6 + 1e-12  # inside: stays inside (here at its edge)
    np.testing.assert_allclose(plan.residual, target - moved, atol=1e-15)
    # nobody within the band: the equality LP as before
    far = dwell_times(velocity, np.array([3.0, 2.0]) * 1e-6, band=0.5e-6)
    assert far.total_time == pytest.approx(dwell_times(velocity, np.array([3.0, 2.0]) * 1e-6).total_time)


def test_the_final_approach_plans_with_the_band():
    """Within final_approach of every goal, motors within final_band of theirs only stay within
    it: a shorter plan on fewer frequencies that still lands every other motor on its goal."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner = Planner(lab_fleet_model(lab), np.full(3, 50e-6), Settings(autostart=False))
    planner.step(np.zeros(3), 0.0, 0.005)
    c = planner.settings
    assert (c.final_approach, c.final_band) == (6e-6, 0.5e-6)
    error = np.array([3.0e-6, -0.3e-6, -2.0e-6])
    exact = planner.steering.plan(error)
    final = planner.steering.plan(error, final=True)
    assert exact.exact and final.exact
    # on lab.yaml: 1.40 s on 2 frequencies against the exact 1.49 s on 3
    assert final.total_time < exact.total_time - 0.05 and final.columns.size < exact.columns.size
    velocity = planner.learned_table.velocity
    moved = velocity[:, final.columns] @ final.times
    np.testing.assert_allclose(moved[[0, 2]], error[[0, 2]], atol=1e-11)
    assert abs(error[1] - moved[1]) <= c.final_band + 1e-11
    np.testing.assert_allclose(velocity[:, exact.columns] @ exact.times, error, atol=1e-11)
    # final_band 0: the exact plan
    planner.set_settings(dataclasses.replace(c, final_band=0.0))
    assert planner.steering.plan(error, final=True).total_time == pytest.approx(exact.total_time)


def test_square_solve_uses_one_frequency_per_motor_and_both_senses():
    frequencies = np.linspace(-3, 3, 7)
    velocity = np.array([np.tanh(frequencies), np.sin(frequencies)]) * 1e-6
    target = np.array([-1.0, 0.5]) * 1e-6
    plan = square_solve(velocity, target)
    assert plan.columns.size == 2
    np.testing.assert_allclose(velocity[:, plan.columns] @ plan.times, target, atol=1e-12)


def test_independence_problems_name_weak_and_proportional_motors():
    velocity = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [1.0, -1.0, 0.0], [0.0, 0.0, 1e-9]]) * 1e-6
    problems = independence_problems(velocity, ["a", "b", "c", "d"], min_speed=2e-7)
    assert any("'d' is too weak" in p for p in problems)
    assert any("'a' moves in proportion to 'b'" in p for p in problems)
    assert not any("'c'" in p for p in problems)


def test_learner_recovers_a_fabricated_motors_deviation_from_its_segments():
    """Segments generated by the decoupled form of a known deviation (scale 0.94, A + 0.02) with
    0.2 um noise: the fit finds the scale and the balance; the visited columns are corrected."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    coefficients = motor_coefficients(lab.motors)
    learner = FleetLearner(coefficients, lab.length_scale, position_noise=0.3e-6)
    true_scale = np.array([0.94, 1.0, 1.05])
    true_propulsion = np.where(coefficients.mask, coefficients.propulsion + np.array([[0.02], [0.0], [-0.01]]), 0.0)
    critical = np.where(coefficients.mask, coefficients.critical_frequencies, 0.0)
    from tugwar_ros.model.analytic import mean_rotation_rate

    rng = np.random.default_rng(5)
    omega = lab.characteristic_frequency
    for frequency in rng.uniform(-12, 12, 300):
        f = 2 * math.pi * frequency / omega
        rates = mean_rotation_rate(f, true_scale[:, None] * critical)
        velocity = lab.length_scale * omega * np.einsum("mn,mn->m", true_propulsion, rates)
        learner.observe(frequency, omega, 2.0, velocity * 2.0 + rng.normal(0, 0.2e-6, 3))
    learner.fit()
    np.testing.assert_allclose(learner.scale, true_scale, atol=0.011)
    np.testing.assert_allclose(learner.propulsion.sum(axis=1), true_propulsion.sum(axis=1), atol=0.006)
    assert "'low': step-out frequencies x0.94" in learner.describe(lab.names)[0]
    prior = np.zeros((3, 5))
    learner.observe_column(2, 10.0, np.array([1e-5, 0.0, -1e-5]))
    corrected = learner.corrected(prior, np.array([-2.0, -1.0, 10.0, 10.4, 11.0]), 0.05)
    np.testing.assert_allclose(corrected[:, 2], [1e-6, 0.0, -1e-6], rtol=0.05)  # data over a zero prior
    reach = 0.05 * 10.4  # the window of the unvisited column
    np.testing.assert_allclose(corrected[:, 3], (1 - 0.4 / reach) * corrected[:, 2])  # fading with distance
    assert not corrected[:, [0, 1, 4]].any()  # the other sense, and beyond the window


def test_a_large_fleet_is_fitted_in_blocks_of_bounded_memory_to_the_same_result(monkeypatch):
    """Motors are fitted independently: in blocks (FIT_CELLS) the fit of 24 motors gives what one block
    gives, and 60 motors with 1500 segments fit within a bounded peak (100 motors took 320 MB)."""
    import tracemalloc

    from tugwar_ros.control import learning

    lab = load_lab(REPO / "config" / "lab.yaml")
    rng = np.random.default_rng(11)

    def fed(copies, segments):
        coefficients = motor_coefficients(list(lab.motors) * copies)
        learner = FleetLearner(coefficients, lab.length_scale)
        count = coefficients.propulsion.shape[0]
        for frequency in rng.uniform(-12, 12, segments):
            learner.observe(frequency, lab.characteristic_frequency, 1.0, rng.normal(0, 1e-6, count))
        return learner

    learner = fed(8, 200)
    monkeypatch.setattr(learning, "FIT_CELLS", 10**12)
    learner.fit()
    whole = learner.helix_scale.copy(), learner.propulsion.copy()
    monkeypatch.setattr(learning, "FIT_CELLS", 31 * 200 * 3 * 5)  # blocks of 5 motors
    learner.fit()
    np.testing.assert_array_equal(learner.helix_scale, whole[0])
    np.testing.assert_allclose(learner.propulsion, whole[1], rtol=1e-12, atol=1e-15)
    monkeypatch.undo()
    learner = fed(20, learning.MAX_SEGMENTS)
    tracemalloc.start()
    try:
        learner.fit()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 200e6, peak


def test_settings_out_of_their_ranges_are_refused_in_one_line():
    """The planner's own ranges (the selector node's parameters take them): control_rate 0 divided by
    zero, a negative resolution built a 5-point table, a NaN tolerance could never be met."""
    for name, value, why in (("control_rate", 0.0, "out of range"), ("frequency_resolution", -0.02, "out of range"),
                             ("goal_tolerance", math.nan, "not a finite number"), ("settle_time", -1.0, "out of range"),
                             ("max_passes", 0, "out of range"), ("robustness", True, "not a finite number")):
        with pytest.raises(TugwarInputError, match=f"^{name} = .* is {why}; allowed: "):
            Settings(**{name: value})


def test_a_motor_beyond_the_searched_scales_is_said_so_once():
    """Segments of a fleet whose 'low' steps out at 1.3x its design (beyond the learner's search,
    x0.85-x1.15): its fitted scales sit on the edge, and the planner says so once, naming that motor
    and no other (a lagging selector had pinned scales there unseen: docs/lab.md)."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner = Planner(lab_fleet_model(lab), np.zeros(3), Settings(autostart=False))
    planner.step(np.zeros(3), 0.0, lab.reference_field)
    coefficients = planner.coefficients
    critical = np.where(coefficients.mask, coefficients.critical_frequencies, 0.0)
    true_scale = np.array([[1.3], [1.0], [1.0]])
    from tugwar_ros.model.analytic import mean_rotation_rate

    rng = np.random.default_rng(11)
    omega = planner.tables.omega
    for frequency in rng.uniform(-12, 12, 200):
        rates = mean_rotation_rate(2 * math.pi * frequency / omega, true_scale * critical)
        velocity = lab.length_scale * omega * np.einsum("mn,mn->m", coefficients.propulsion, rates)
        planner.learner.observe(frequency, omega, 1.0, velocity + rng.normal(0, 0.2e-6, 3))
    logs = []
    for _ in range(2):
        log = []
        planner.fit(log)
        logs.append([text for level, text in log if "edge of the searched range" in text])
    assert planner.learner.at_search_edge().tolist() == [True, False, False]
    assert len(logs[0]) == 1 and "edge of the searched range (x0.85-x1.15): 'low': " in logs[0][0], logs[0]
    assert logs[1] == []  # said once


def test_learner_fits_each_helixs_own_step_out_scale():
    """Segments from helices that step out off their design by different factors (x0.88, x1.0,
    x0.95 on 'low'): the per-helix fit (one sweep over the helices) finds them within two grid
    steps (here x0.90 for x0.88); one common scale cannot,
    and the learned velocity near the step-outs is much closer to the truth than the common fit's."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    coefficients = motor_coefficients(lab.motors)
    critical = np.where(coefficients.mask, coefficients.critical_frequencies, 0.0)
    true_scale = np.ones_like(critical)
    true_scale[0, :3] = [0.88, 1.0, 0.95]
    from tugwar_ros.model.analytic import mean_rotation_rate

    omega = lab.characteristic_frequency
    rng = np.random.default_rng(7)

    def velocity(frequencies):
        rates = mean_rotation_rate(2 * math.pi * np.asarray(frequencies)[None, :, None] / omega,
                                   (true_scale * critical)[:, None, :])
        return lab.length_scale * omega * np.einsum("mn,mfn->mf", coefficients.propulsion, rates)

    learner = FleetLearner(coefficients, lab.length_scale, position_noise=0.2e-6)
    frequencies = rng.uniform(-12, 12, 400)
    moved = velocity(frequencies) * 2.0 + rng.normal(0, 0.2e-6, (3, frequencies.size))
    for k, frequency in enumerate(frequencies):
        learner.observe(frequency, omega, 2.0, moved[:, k])
    learner.fit()
    helices = coefficients.mask[0]
    np.testing.assert_allclose(learner.helix_scale[0][helices], true_scale[0][helices], atol=0.021)
    np.testing.assert_allclose(learner.helix_scale[1:][coefficients.mask[1:]], 1.0, atol=0.011)
    assert "(helices x0.90, x1.00, x0.95" in learner.describe(lab.names)[0]
    # against the common-scale fit (the per-helix step skipped): near the step-outs it is far off
    grid = np.linspace(0.2, 12, 600)
    nondimensional = 2 * math.pi * grid / omega
    design = lab.length_scale * omega * np.einsum(
        "mn,mfn->mf", coefficients.propulsion, mean_rotation_rate(nondimensional[None, :, None], critical[:, None, :]))
    per_helix = np.abs(design + learner.velocity_change(nondimensional, omega) - velocity(grid))[0].max()
    learner.helix_scale = np.repeat(learner.scale[:, None], critical.shape[1], axis=1)
    learner.propulsion = learner.solve(learner.helix_scale[None])[0][0]
    common = np.abs(design + learner.velocity_change(nondimensional, omega) - velocity(grid))[0].max()
    assert per_helix < 0.3 * common


def mean_field_fleet():
    """The shipped lab's motors moving as the mean-field closure of Eq (18) says, with 'low''s
    helices stepping out at x0.95, x1.05, x1.0 of their design and 'mid''s balance off by +0.01;
    300 noisy 2 s segments of them (seeded)."""
    from tugwar_ros.model.mean_field import mean_field_rates, torque_feedback

    lab = load_lab(REPO / "config" / "lab.yaml")
    coefficients = motor_coefficients(lab.motors)
    mask = coefficients.mask
    true_scale = np.ones(mask.shape)
    true_scale[0, :3] = [0.95, 1.05, 1.0]
    propulsion = np.where(mask, coefficients.propulsion, 0.0)
    true_propulsion = propulsion.copy()
    true_propulsion[1, 0] += 0.01
    omega = lab.characteristic_frequency

    def velocity(frequencies):
        f = 2 * math.pi * np.asarray(frequencies) / omega
        rates = mean_field_rates(np.abs(f)[:, None], true_scale * coefficients.isolated_gain,
                                 torque_feedback(coefficients), propulsion, mask) * np.sign(f)[:, None, None]
        return lab.length_scale * omega * np.einsum("mn,fmn->mf", true_propulsion, rates)

    rng = np.random.default_rng(11)
    frequencies = rng.uniform(-12, 12, 300)
    moved = velocity(frequencies) * 2.0 + rng.normal(0, 0.1e-6, (3, frequencies.size))

    def learner(form):
        fitted = FleetLearner(coefficients, lab.length_scale, position_noise=0.1e-6, form=form)
        for k, frequency in enumerate(frequencies):
            fitted.observe(frequency, omega, 2.0, moved[:, k])
        return fitted

    return lab, coefficients, true_scale, propulsion, velocity, learner


def test_mean_field_learner_recovers_step_out_scales_of_the_coupled_closure():
    """The learner in the closure's form (model: mean-field) finds the scales of
    :func:`mean_field_fleet` on its 0.01 grid and the learned table is within a third of the
    decoupled learner's largest error on the same segments (whose form cannot follow the coupled
    cusps)."""
    from tugwar_ros.model.mean_field import mean_field_rates, torque_feedback

    lab, coefficients, true_scale, propulsion, velocity, learner = mean_field_fleet()
    mask, omega = coefficients.mask, lab.characteristic_frequency
    grid = np.linspace(0.2, 12, 400)
    nondimensional = 2 * math.pi * grid / omega
    design = lab.length_scale * omega * np.stack([
        np.einsum("mn,fmn->mf", propulsion, mean_field_rates(nondimensional[:, None], coefficients.isolated_gain,
                                                            torque_feedback(coefficients), propulsion, mask)),
        np.einsum("mn,mfn->mf", propulsion, mean_rotation_rate(nondimensional[None, :, None],
                                                               coefficients.critical_frequencies[:, None, :]))])
    off, learners = {}, {}
    for form, start in zip(("mean-field", "decoupled"), design):
        learners[form] = learner(form)
        learners[form].fit()
        off[form] = np.abs(start + learners[form].velocity_change(nondimensional, omega) - velocity(grid)).max()
    fitted = learners["mean-field"]
    np.testing.assert_allclose(fitted.helix_scale[mask], true_scale[mask], atol=0.011)
    assert fitted.propulsion[1].sum() - propulsion[1].sum() == pytest.approx(0.01, abs=0.002)
    assert off["mean-field"] < 0.2e-6 and off["mean-field"] < 0.4 * off["decoupled"]  # 0.14 and 0.42 um/s
    with pytest.raises(TugwarInputError, match="learner form = 'coupled'; allowed: decoupled, mean-field"):
        FleetLearner(coefficients, lab.length_scale, form="coupled")


def test_mean_field_refits_search_near_the_last_scales_and_fully_every_tenth_time(monkeypatch):
    """Refits of the mean-field form search each helix within +-3 grid steps of its last scale
    (7 candidates instead of 31, no common pass): from the full fit's scales they stay at the truth
    and never raise the cost; one far from the truth walks to its window's edge, and the next fit
    is a full search again, which finds it; a full search comes every tenth fit anyway.  The
    decoupled form (the default) searches fully every time."""
    from tugwar_ros.control import learning

    lab, coefficients, true_scale, _, _, learner = mean_field_fleet()
    mask = coefficients.mask
    fitted = learner("mean-field")
    sizes = []
    pick = fitted.pick
    monkeypatch.setattr(fitted, "pick", lambda candidates: sizes.append(candidates.shape[0]) or pick(candidates))
    fitted.fit()
    assert sizes == [31] * 4 and fitted.local_fits == 0
    np.testing.assert_allclose(fitted.helix_scale[mask], true_scale[mask], atol=0.011)

    def cost(scales):
        return fitted.solve(scales[None])[1][0]

    for _ in range(3):
        before, sizes[:] = fitted.helix_scale.copy(), []
        fitted.fit()
        assert sizes == [7] * 3 and np.all(cost(fitted.helix_scale) <= cost(before) + 1e-30)
    np.testing.assert_allclose(fitted.helix_scale[mask], true_scale[mask], atol=0.011)
    assert fitted.local_fits == 3
    fitted.helix_scale[0, 0] = 1.05  # 10 steps above low's first helix
    fitted.fit()
    assert fitted.helix_scale[0, 0] == pytest.approx(1.02) and fitted.local_fits is None  # its window's edge
    sizes[:] = []
    fitted.fit()
    assert sizes == [31] * 4 and fitted.helix_scale[0, 0] == pytest.approx(true_scale[0, 0], abs=0.011)
    for _ in range(learning.FULL_SEARCH_EVERY):
        fitted.fit()
    assert fitted.local_fits == learning.FULL_SEARCH_EVERY
    sizes[:] = []
    fitted.fit()
    assert sizes == [31] * 4 and fitted.local_fits == 0
    decoupled = learner("decoupled")
    decoupled.fit()
    decoupled.fit()
    assert decoupled.local_fits == 0  # full every time


@pytest.mark.slow
def test_a_calibration_sweep_runs_once_per_fleet_over_the_lps_columns():
    """identify_points N: +F then -F at N frequencies spread over the positive LP columns, learned in
    the mean-field form (bench_control's calibrated row on the shipped lab), then placed by the
    truth; new goals (and restarts) after it reuse what was learned: no second sweep."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner, result = closed_loop(lab, Settings(model="mean-field", identify=True, identify_dwell=0.5,
                                                identify_points=20))
    assert result.mode is Mode.HOLDING and planner.learner.form == "mean-field"
    truth = np.abs(np.array(result.final_truth) - lab.goals() @ lab.rotation_axis)
    assert np.all(truth <= planner.settings.goal_tolerance)
    texts = [text for _, _, text in result.log]
    assert any(text.startswith("identification sweep: 40 dwells of 0.5 s at 20 frequencies from +") and
               text.endswith("Hz and back (20 s)") for text in texts)
    visited = np.unique(np.round(np.abs([f for f, m in zip(result.frequency, result.modes)
                                         if m is Mode.IDENTIFYING]), 6))
    offered = planner.table.frequencies[planner.tables.columns]
    assert visited.size == 20 and np.isin(visited, np.round(offered[offered > 0], 6)).all()
    assert visited.min() < 0.2 * visited.max()  # spread over the columns, not bunched
    segments = planner.learner.count
    planner.set_goals(planner.goals + 5e-6)
    assert planner.mode is Mode.WAITING
    step = planner.step(result.measured[-1], result.stamps[-1] + 0.05, lab.reference_field)
    assert step.mode is Mode.MOVING and planner.learner.count >= segments


def test_a_sweep_cut_short_by_a_restart_runs_again():
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner = Planner(lab_fleet_model(lab), np.full(3, 10e-6), Settings(identify=True, identify_points=5))
    modes = [planner.step(np.zeros(3), k / 20, 0.005).mode for k in range(40)]  # 2 s of a 10 s sweep
    assert modes[-1] is Mode.IDENTIFYING
    planner.restart()
    assert planner.step(np.zeros(3), 2.05, 0.005).mode is Mode.IDENTIFYING


@pytest.mark.parametrize("value, problem", [(2.5, "not a whole number"), (121, "out of range"), (-1, "out of range")])
def test_identify_points_is_a_bounded_count(value, problem):
    with pytest.raises(TugwarInputError, match=f"identify_points = {value!r} is {problem}; allowed: 0 .. 120"):
        Settings(identify_points=value)


def test_identification_sweep_visits_each_motors_fastest_frequency_both_ways():
    lab = load_lab(REPO / "config" / "lab.yaml")
    fits = []
    original = Planner.fit

    def recorded(self, log, force=False):
        fits.append((self.mode, force))
        original(self, log, force)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Planner, "fit", recorded)
        planner, result = closed_loop(lab, Settings(identify=True, identify_dwell=1.0))
    # no periodic fit while the sweep's fixed commands run: one when it ends, then the periodic ones
    assert [force for mode, force in fits if mode is Mode.IDENTIFYING] == [True]
    assert sum(mode is Mode.MOVING for mode, _ in fits) > 10
    texts = [text for _, _, text in result.log]
    sweep = next(text for text in texts if text.startswith("identification sweep"))
    assert "6 dwells of 1 s" in sweep
    identifying = [stamp for stamp, mode in zip(result.stamps, result.modes) if mode is Mode.IDENTIFYING]
    assert identifying and max(identifying) - min(identifying) == pytest.approx(6.0, abs=0.1)
    learned = [text for text in texts if text.startswith("learned from")]
    assert any("'low'" in text for text in learned) and any("'high'" in text for text in learned)
    # the form docs/lab.md and docs/control.md quote: per motor that changed, its overall scale, its
    # helices' and its balance, "; " between motors
    motor = re.compile(r"'(low|mid|high)': step-out frequencies x\d\.\d{3} \(helices (x\d\.\d{2}, )*x\d\.\d{2}\), "
                       r"Sigma A = [+-]\d\.\d{4} \(design [+-]\d\.\d{4}\)")
    for text in learned:
        head, _, motors = text.partition(": ")
        assert re.fullmatch(r"learned from \d+ segments", head), text
        assert all(motor.fullmatch(part) for part in motors.split("; ")), text
    assert result.mode is Mode.HOLDING


def test_fleet_takes_motors_and_arrays_not_the_lab_file():
    lab = load_lab(REPO / "config" / "lab.yaml")
    fleet = Fleet(lab.motors, lab.positions(), axis=lab.rotation_axis, length_scale=lab.length_scale,
                  omega_per_tesla=lab.characteristic_frequency / lab.reference_field)
    np.testing.assert_allclose(fleet.positions(), lab.positions())
    model = FleetModel(tuple(lab.names), tuple(lab.motors), lab.length_scale,
                       lab.characteristic_frequency / lab.reference_field)
    assert model == lab_fleet_model(lab)


def feed_steady_motion(planner, velocity, until, rate=20.0):
    """The planner at its rest frequency (autostart off) fed positions moving at ``velocity`` (M,) m/s."""
    for k in range(int(round(until * rate)) + 1):
        stamp = k / rate
        planner.step(velocity * stamp, stamp, 0.005)


def test_a_long_dwell_is_learned_from_in_one_second_segments():
    """A constant command is cut into 1 s segments after the 0.3 s transient: two are observed by
    2.35 s (with the former 2 s segments only one, closed at 2.3 s)."""
    from tugwar_ros.control.segments import LEARN_TRANSIENT, SEGMENT_LENGTH

    lab = load_lab(REPO / "config" / "lab.yaml")
    planner = Planner(lab_fleet_model(lab), np.full(3, 50e-6), Settings(autostart=False))
    velocity = np.array([1e-6, -2e-6, 0.5e-6])
    feed_steady_motion(planner, velocity, 2.35)
    assert (LEARN_TRANSIENT, SEGMENT_LENGTH) == (0.3, 1.0)
    assert planner.learner.count == 2
    durations = planner.learner.speed_unit / (lab.length_scale * planner.tables.omega)
    assert np.all((durations >= 1.0 - 1e-9) & (durations <= 1.0 + 0.05 + 1e-9))  # at most one slot more
    np.testing.assert_allclose(planner.learner.displacement, durations[:, None] * velocity[None], atol=1e-12)
    assert planner.mode is Mode.WAITING


@pytest.mark.parametrize("model", ["coupled", "mean-field"])
def test_the_coupled_table_is_not_corrected_for_its_own_coupling(model):
    """model: coupled (or its closed form, mean-field). Motors that move exactly as the design table
    says (here at 7.2 Hz, where it differs from the decoupled form by > 1 um/s) leave nothing to
    learn.  Coupled: the decoupled fit sees the observations minus the table's coupling (before, the
    fit took the coupling up once more: 2.2 um/s off); mean-field: the learner fits that form itself."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    settings = Settings(autostart=False, model=model, rest_frequency=7.2, position_noise=0.2e-6)
    planner = Planner(lab_fleet_model(lab), np.full(3, 50e-6), settings)
    planner.step(np.zeros(3), 0.0, 0.005)
    column = int(np.argmin(np.abs(planner.model_table.frequencies - 7.2)))
    if model == "coupled":
        assert planner.learner.form == "decoupled" and np.abs(planner.tables.coupling[:, column]).max() > 1e-6
    else:
        assert planner.learner.form == "mean-field" and planner.tables.coupling is None
        decoupled = Planner(lab_fleet_model(lab), np.full(3, 50e-6), dataclasses.replace(settings, model="decoupled"))
        decoupled.step(np.zeros(3), 0.0, 0.005)
        assert np.abs(planner.model_table.velocity - decoupled.model_table.velocity)[:, column].max() > 1e-6
    velocity = planner.model_table.velocity[:, column]
    for k in range(1, 200):
        planner.step(velocity * k / 20, k / 20, 0.005)
    assert planner.learner.count >= 5
    np.testing.assert_allclose(planner.learner.scale, 1.0)
    np.testing.assert_allclose(planner.learned_table.velocity, planner.model_table.velocity, atol=0.05e-6)


def test_a_settled_mean_near_the_tolerance_is_not_placed_until_it_is_sure():
    """Placed (holding) needs every motor within tolerance with its measurement's uncertainty: 1.9 um
    off by the mean of noisy frames (three standard errors 0.8 um) is a correction, not placed; the
    same mean from steady frames is placed."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    planner = Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings())
    planner.ensure_table(lab.reference_field, [])
    planner.now = 10.0
    offset = np.zeros(planner.goals.size)
    offset[0] = 1.9e-6
    for spread, placed in ((0.6e-6, False), (0.01e-6, True)):
        signs = np.array([1.0, -1.0] * 3)
        planner.settler.samples = [(planner.now - 0.2 + 0.03 * k, planner.goals - offset + np.eye(1, offset.size)[0]
                                    * spread * sign) for k, sign in enumerate(signs)]
        settled, uncertainty = planner.settler.settled_error(planner.now, planner.goals, planner.goals,
                                                             planner.settings)
        assert settled[0] == pytest.approx(1.9e-6)
        assert uncertainty[0] == pytest.approx(3 * spread * math.sqrt(6 / 5) / math.sqrt(6))
        log = []
        assert planner.finish_if_placed(settled, uncertainty, log) is placed
        assert (planner.mode is Mode.HOLDING) is placed


def test_the_planner_plans_on_the_table_design_table_gives_it():
    """``design_table`` is the one seam for the model the planner starts from (the benchmark's
    known-table diagnostic hands it the realized table): a table twice as fast halves the plan."""
    lab = load_lab(REPO / "config" / "lab.yaml")
    fleet, goals = lab_fleet_model(lab), lab.goals() @ lab.rotation_axis
    start = lab.positions() @ lab.rotation_axis

    class TwiceAsFast(Planner):
        def design_table(self, amplitude):
            table = super().design_table(amplitude)
            return dataclasses.replace(table, velocity=2.0 * table.velocity)

    plans = []
    for kind in (Planner, TwiceAsFast):
        planner = kind(fleet, goals, Settings(learn=False, robustness=0.0))
        planner.step(start, 0.0, lab.reference_field)
        plans.append(planner.steering.plan(goals - start))
    assert plans[0].exact and plans[1].exact
    assert plans[1].total_time == pytest.approx(0.5 * plans[0].total_time, rel=1e-6)
    np.testing.assert_allclose(plans[1].times, 0.5 * plans[0].times, rtol=1e-6)


def test_a_coupled_table_is_averaged_on_150_frequencies_and_interpolated(monkeypatch):
    """`model: coupled` (docs/lab.md): Eq (18) averaged once on 150 positive frequencies (plus 0),
    interpolated onto the table's grid and mirrored (U(-F) = -U(F)); at the averaged frequencies
    the table is the average itself."""
    from tugwar_ros.control import tables
    from tugwar_ros.model import motor_coefficients, velocity_profile

    lab = load_lab(REPO / "config" / "lab.yaml")
    calls = []

    def counted(coefficients, nondimensional, model="decoupled", **options):
        calls.append((model, np.size(nondimensional)))
        return velocity_profile(coefficients, nondimensional, model=model, **options)

    monkeypatch.setattr(tables, "velocity_profile", counted)
    omega = lab.characteristic_frequency
    table = tables.velocity_table(lab.motors, omega, lab.length_scale, lab.reference_field,
                                  max_frequency=15.0, resolution=0.02, model="coupled")
    assert calls == [("coupled", tables.COUPLED_POINTS + 1)]
    assert table.frequencies.size == 1501
    np.testing.assert_array_equal(table.velocity[:, ::-1], -table.velocity)
    averaged = np.array([4.0, 9.5])  # on the 0.1 Hz grid of the averages
    direct = lab.length_scale * omega * velocity_profile(
        motor_coefficients(lab.motors), 2 * math.pi * averaged / omega, model="coupled").velocity
    columns = np.searchsorted(table.frequencies, averaged - 1e-9)
    np.testing.assert_allclose(table.velocity[:, columns], direct, rtol=1e-9, atol=1e-15)


def test_the_band_log_says_none_where_a_motor_has_no_band():
    """config/fleet8.yaml's overlapping bands vanish in the robust table: the start-up line says so in
    words (it printed 'nan-nan Hz')."""
    lab = load_lab(REPO / "config" / "fleet8.yaml")
    log = []
    Planner(lab_fleet_model(lab), lab.goals() @ lab.rotation_axis, Settings()).ensure_table(lab.reference_field, log)
    (line,) = [text for _, text in log if "bands: " in text]
    assert "nan" not in line and "m2 none (selectivity >= 5 nowhere)" in line
    assert re.search(r"m1 \d+\.\d{2}-\d+\.\d{2} Hz \(best selectivity ", line)
