"""Reference trajectories: continuity, derivatives, extents, rest at the ends."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtt.control.trajectories import (
    PAPER_TRAJECTORIES,
    Circle,
    Constant,
    ForceRamp,
    Linear,
    LinearBackAndForth,
    MinimumJerk,
    Piecewise,
    paper_trajectory,
)
from vtt.errors import ControlError

START = np.array([0.1, -0.2, 0.9])
NAMES = list(PAPER_TRAJECTORIES)
CIRCLES = [n for n in NAMES if n.endswith("_circle")]


def samples(trajectory, n=20001):
    return np.linspace(0.0, trajectory.duration, n)


def speed_bound(name):
    """Peak speed from the chosen periods, computed independently of the code."""
    spec = PAPER_TRAJECTORIES[name]
    if "radius" in spec:
        return spec["radius"] * 2 * math.pi / spec["period"]
    amplitude = spec["amplitude"]
    low, high = (-amplitude, amplitude) if np.isscalar(amplitude) else amplitude
    travel = 2 * (high - low) if low < 0 else 2 * high  # 0 -> high -> low -> 0
    return 15 / 8 * travel / spec["period"]  # minimum-jerk legs peak at 15/8 of the mean


def test_paper_trajectory_names_are_the_reported_ones():
    assert NAMES == [
        "x_line",
        "y_line",
        "z_line",
        "xy_circle",
        "yz_circle",
        "xz_circle",
        "oblique_circle",
    ]


@pytest.mark.parametrize("name", NAMES)
def test_paper_trajectory_has_no_jump_larger_than_its_peak_speed_allows(name):
    trajectory = paper_trajectory(name, START)
    t = samples(trajectory)
    steps = np.linalg.norm(np.diff(trajectory.position(t), axis=0), axis=1)
    assert np.max(steps) <= speed_bound(name) * (t[1] - t[0]) * (1 + 1e-6)
    assert np.max(np.linalg.norm(trajectory.velocity(t), axis=1)) <= speed_bound(name) * (1 + 1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_paper_trajectory_velocity_and_acceleration_match_finite_differences(name):
    trajectory = paper_trajectory(name, START)
    t = samples(trajectory, 3001)[1:-1]
    h = 1e-4
    dp = (trajectory.position(t + h) - trajectory.position(t - h)) / (2 * h)
    dv = (trajectory.velocity(t + h) - trajectory.velocity(t - h)) / (2 * h)
    scale_v = np.max(np.abs(trajectory.velocity(t)))
    scale_a = np.max(np.abs(trajectory.acceleration(t)))
    assert np.max(np.abs(dp - trajectory.velocity(t))) < 1e-6 * scale_v
    # the acceleration is continuous, but a finite difference straddling a leg's end is not exact
    assert np.max(np.abs(dv - trajectory.acceleration(t))) < 1e-3 * scale_a


@pytest.mark.parametrize("name", NAMES)
def test_paper_trajectory_starts_and_ends_at_rest_at_start(name):
    trajectory = paper_trajectory(name, START)
    ends = [0.0, trajectory.duration]
    np.testing.assert_allclose(trajectory.position(ends), [START, START], atol=1e-12)
    np.testing.assert_allclose(trajectory.velocity(ends), 0.0, atol=1e-12)
    np.testing.assert_allclose(trajectory.acceleration(ends), 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("name", "axis", "low", "high"),
    [("x_line", 0, -0.5, 0.5), ("y_line", 1, -0.35, 0.35), ("z_line", 2, 0.0, 0.5)],
)
def test_line_reaches_the_papers_extremes_along_its_axis_only(name, axis, low, high):
    offsets = paper_trajectory(name, START).position(samples(paper_trajectory(name, START)))
    offsets = offsets - START
    assert offsets[:, axis].min() == pytest.approx(low, abs=1e-9)
    assert offsets[:, axis].max() == pytest.approx(high, abs=1e-9)
    others = [i for i in range(3) if i != axis]
    np.testing.assert_allclose(offsets[:, others], 0.0, atol=1e-15)


@pytest.mark.parametrize("name", CIRCLES)
def test_circle_has_radius_0_2_about_its_centre_and_lies_in_its_plane(name):
    circle = paper_trajectory(name, START)
    p = circle.position(samples(circle))
    np.testing.assert_allclose(np.linalg.norm(p - circle.center, axis=1), 0.2, atol=1e-12)
    np.testing.assert_allclose((p - circle.center) @ circle.normal, 0.0, atol=1e-12)
    # a full turn: the path reaches the point opposite the start
    assert np.max(np.linalg.norm(p - START, axis=1)) == pytest.approx(0.4, abs=1e-6)


@pytest.mark.parametrize(
    ("name", "normal"),
    [
        ("xy_circle", (0, 0, 1)),
        ("yz_circle", (1, 0, 0)),
        ("xz_circle", (0, 1, 0)),
        ("oblique_circle", np.ones(3) / math.sqrt(3)),
    ],
)
def test_circle_plane_has_the_documented_normal(name, normal):
    circle = paper_trajectory(name, START)
    assert abs(float(np.dot(circle.normal, normal))) == pytest.approx(1.0)


def test_oblique_circle_moves_each_coordinate_by_the_same_extent():
    circle = paper_trajectory("oblique_circle", START)
    extent = np.ptp(circle.position(samples(circle)), axis=0)
    np.testing.assert_allclose(extent, 2 * 0.2 * math.sqrt(2 / 3), rtol=1e-6)


@pytest.mark.parametrize("name", ["yz_circle", "xz_circle", "oblique_circle", "z_line"])
def test_vertical_paper_motions_never_go_below_the_start_height(name):
    trajectory = paper_trajectory(name, START)
    assert trajectory.position(samples(trajectory))[:, 2].min() >= START[2] - 1e-12


def test_circle_runs_at_two_pi_over_period_between_its_speed_ramps():
    circle = Circle([0, 0, 0], 0.3, "xz", period=20.0, cycles=2, ramp_time=4.0)
    assert circle.duration == pytest.approx(2 * 20.0 + 4.0)
    t = np.linspace(4.0, circle.duration - 4.0, 101)
    np.testing.assert_allclose(np.linalg.norm(circle.velocity(t), axis=1), 0.3 * 2 * math.pi / 20)


def test_circle_with_fractional_cycles_ends_at_the_matching_angle():
    circle = Circle([1, 2, 3], 0.5, "xy", period=10.0, cycles=0.25, start_phase=0.0)
    np.testing.assert_allclose(circle.position(circle.duration), [1, 2.5, 3], atol=1e-12)


def test_minimum_jerk_meets_its_boundary_conditions_and_closed_form_midpoint():
    start, goal, duration = np.array([0.1, 0.2, -0.3]), np.array([0.6, -0.4, 0.5]), 4.0
    segment = MinimumJerk(start, goal, duration)
    np.testing.assert_allclose(segment.position([0.0, duration]), [start, goal])
    np.testing.assert_allclose(segment.velocity([0.0, duration]), 0.0, atol=1e-15)
    np.testing.assert_allclose(segment.acceleration([0.0, duration]), 0.0, atol=1e-15)
    np.testing.assert_allclose(segment.position(duration / 2), (start + goal) / 2)
    np.testing.assert_allclose(segment.velocity(duration / 2), 15 / 8 * (goal - start) / duration)
    np.testing.assert_allclose(segment.acceleration(duration / 2), 0.0, atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(
    start=st.floats(-5, 5),
    goal=st.floats(-5, 5),
    duration=st.floats(0.1, 100),
    tau=st.floats(0, 1),
)
def test_minimum_jerk_matches_the_quintic_polynomial(start, goal, duration, tau):
    segment = MinimumJerk(start, goal, duration)
    expected = start + (goal - start) * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    assert float(segment.position(tau * duration)) == pytest.approx(expected, abs=1e-9)


def test_force_ramp_rises_at_10_newton_per_second_then_holds():
    ramp = ForceRamp(hold_value=60.0, hold_time=5.0)
    assert ramp.rate == 10.0
    assert ramp.duration == pytest.approx(6.0 + 5.0)
    t = np.linspace(0.0, 5.9, 60)
    np.testing.assert_allclose(np.diff(ramp.position(t)) / np.diff(t), 10.0)
    np.testing.assert_allclose(ramp.position(np.linspace(6.0, 11.0, 11)), 60.0)
    np.testing.assert_allclose(ramp.position([20.0, 1e6]), 60.0)  # holds past its end


def test_force_ramp_down_from_a_start_value_and_along_a_direction():
    down = ForceRamp(0.0, rate=4.0, start=12.0)
    assert down.duration == pytest.approx(3.0)
    assert float(down.position(1.0)) == pytest.approx(8.0)
    assert float(down.velocity(1.0)) == pytest.approx(-4.0)
    along_z = ForceRamp(30.0, 2.0, direction=(0.0, 0.0, 2.0))
    np.testing.assert_allclose(along_z.position(1.5), [0.0, 0.0, 15.0])
    assert along_z.position(np.zeros((4, 2))).shape == (4, 2, 3)


def test_outside_its_time_span_a_trajectory_holds_at_rest():
    segment = Linear([0, 0, 0], [1, 0, 0], 2.0)
    np.testing.assert_allclose(segment.position([-1.0, 3.0]), [[0, 0, 0], [1, 0, 0]])
    np.testing.assert_allclose(
        segment.velocity([-1.0, 1.0, 3.0]), [[0, 0, 0], [0.5, 0, 0], [0, 0, 0]]
    )


def test_piecewise_plays_segments_in_time_order():
    path = Piecewise([MinimumJerk(0.0, 1.0, 2.0), Constant(1.0, 3.0), Linear(1.0, -1.0, 1.0)])
    assert path.duration == pytest.approx(6.0)
    assert float(path.position(1.0)) == pytest.approx(0.5)
    assert float(path.position(4.0)) == pytest.approx(1.0)
    assert float(path.position(5.5)) == pytest.approx(0.0)
    assert list(path.segment_index(np.array([0.0, 2.0, 4.99, 5.0, 6.0]))) == [0, 1, 1, 2, 2]


def test_piecewise_refuses_a_jump_between_segments():
    with pytest.raises(ControlError, match="segment 1 starts at"):
        Piecewise([Linear(0.0, 1.0, 1.0), Linear(1.5, 2.0, 1.0)])


def test_line_with_constant_speed_legs_keeps_the_mean_speed_on_each_leg():
    line = LinearBackAndForth([0, 0, 0], "x", 0.5, period=8.0, smooth=False)
    np.testing.assert_allclose(
        line.velocity([1.0, 4.0, 7.0]), [[0.25, 0, 0], [-0.25, 0, 0], [0.25, 0, 0]]
    )


def test_line_repeats_its_cycles():
    line = LinearBackAndForth([0, 0, 0], (0, 1, 1), (0.0, 0.2), period=10.0, cycles=3)
    assert line.duration == pytest.approx(30.0)
    tops = line.position([5.0, 15.0, 25.0])
    np.testing.assert_allclose(tops, np.tile(0.2 * np.array([0, 1, 1]) / math.sqrt(2), (3, 1)))


def test_trajectory_arrays_are_read_only():
    circle = paper_trajectory("oblique_circle", START)
    for array in (circle.center, circle.normal, *circle.basis, MinimumJerk(0, 1, 1).goal):
        with pytest.raises(ValueError):
            array[...] = 0.0


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: paper_trajectory("w_line", START), "valid: \\['x_line'"),
        (lambda: Circle([0, 0, 0], 0.2, "xw", 10.0), "valid: \\['xy', 'xz', 'yz'\\]"),
        (lambda: Circle([0, 0, 0], 0.2, (0, 0, 0), 10.0), "non-zero"),
        (lambda: Circle([0, 0, 0], 0.2, "xy", 10.0, cycles=0.5, ramp_time=6.0), "overlap"),
        (lambda: LinearBackAndForth([0, 0, 0], "w", 0.5, 10.0), "not an axis"),
        (lambda: LinearBackAndForth([0, 0, 0], "x", 0.5, 10.0, cycles=1.5), "positive integer"),
        (lambda: MinimumJerk([0, 0], [1, 1], 1.0), "shape"),
        (lambda: MinimumJerk(0.0, 1.0, 0.0), "duration must be finite and > 0"),
        (lambda: ForceRamp(10.0, rate=-1.0), "ramp rate"),
        (lambda: Linear(0.0, 1.0, 1.0).position(math.nan), "finite"),
    ],
)
def test_bad_input_raises_a_control_error_saying_what_is_valid(build, message):
    with pytest.raises(ControlError, match=message):
        build()


ONE_TIME_CASES = {
    **{name: paper_trajectory(name, START) for name in NAMES},
    "minimum_jerk": MinimumJerk(START, START + 0.3, 7.0),
    "minimum_jerk_scalar": MinimumJerk(2.0, -1.0, 3.0),
    "linear": Linear(START, START - 0.2, 4.0),
    "line_constant_speed": LinearBackAndForth(START, "y", 0.3, period=9.0, smooth=False),
    "force_ramp": ForceRamp(60.0, 5.0, rate=10.0),
    "force_ramp_down": ForceRamp(-20.0, 2.0, rate=4.0, start=10.0, direction=(1.0, 0.0, 1.0)),
    "constant": Constant(START, 5.0),
    "piecewise": Piecewise(
        [MinimumJerk(0.0, 1.0, 2.0), Constant(1.0, 3.0), Linear(1.0, -1.0, 1.0)]
    ),
    "circle_without_ramps": Circle(START, 0.1, "xz", 6.0, cycles=1.5, ramp_time=0.0),
}


@pytest.mark.parametrize("name", list(ONE_TIME_CASES))
def test_a_trajectory_at_one_time_equals_it_sampled_over_an_array(name):
    # A runner asks for one time per tick: that path computes with scalar arithmetic and
    # must give what the vectorised evaluation gives, at the ends, the joints between
    # segments and outside the time span too.
    trajectory = ONE_TIME_CASES[name]
    T = trajectory.duration
    times = np.concatenate([[-1.0, 0.0, T, T + 2.0], np.linspace(0.0, T, 397)])
    if isinstance(trajectory, (Piecewise, LinearBackAndForth)):
        path = trajectory if isinstance(trajectory, Piecewise) else trajectory.path
        times = np.concatenate([times, path.starts, np.nextafter(path.starts, -np.inf)])
    for method in (trajectory.position, trajectory.velocity, trajectory.acceleration):
        sampled = method(times)
        for t, expected in zip(times.tolist(), sampled, strict=True):
            one = method(t)
            assert one.shape == expected.shape and one.flags.writeable
            np.testing.assert_allclose(one, expected, rtol=1e-12, atol=1e-12)
    assert np.array_equal(trajectory.position(2), trajectory.position(np.array(2.0)))
