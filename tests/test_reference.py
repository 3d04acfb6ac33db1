"""Tests of ``phantom_mmac.envs.reference``: exact trajectories and their derivatives."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phantom_mmac.envs.reference import (
    HOME_POSE,
    REFERENCE_KINDS,
    FilteredSquareWave,
    QuinticMove,
    Reference,
    SetPoint,
    Sinusoid,
    as_reference,
    make_reference,
)

# One representative of every kind, with per-joint parameters where the kind allows them.
CASES: dict[str, Reference] = {
    "filtered_square": FilteredSquareWave(),
    "filtered_square_per_joint": FilteredSquareWave(
        amplitude=[0.3, 0.0, -0.2], period=3.0, omega_n=4.0, home=[0.1, -0.2, 0.6]
    ),
    "sinusoid": Sinusoid(amplitude=[0.3, 0.2, 0.1], frequency_hz=[1.5, 0.5, 0.25], phase=0.4),
    "quintic": QuinticMove(start=[0.0, 0.1, 0.5], goal=[0.4, -0.3, 0.9], duration=2.0),
    "setpoint": SetPoint([0.2, -0.1, 0.7]),
}


def _switch_times(ref: Reference) -> np.ndarray:
    """Instants where ddq_des (or q_des''') is discontinuous: finite differences stay off them."""
    if isinstance(ref, FilteredSquareWave):
        return np.arange(0.0, 40.0, ref.period / 2)
    if isinstance(ref, QuinticMove):
        return np.array([0.0, ref.duration])
    return np.array([])


@pytest.mark.parametrize("name", list(CASES))
def test_derivatives_match_central_differences(name: str) -> None:
    ref = CASES[name]
    h = 1e-5
    t = np.random.default_rng(0).uniform(-1.0, 30.0, 400)
    t = t[np.all(np.abs(t[:, None] - _switch_times(ref)) > 10 * h, axis=1)]
    q, dq, ddq = ref(t)
    q_p, dq_p, _ = ref(t + h)
    q_m, dq_m, _ = ref(t - h)
    # Central-difference error <= h²/6 max|f'''| + 2 eps max|f| / h. The largest third
    # derivative here is the 1.5 Hz sinusoid's ddq''' = A (2πf)⁴ ≈ 2.4e3, giving ~4e-8, and
    # rounding adds ~1e-10; 1e-6 relative to the derivative's scale leaves margin, yet any
    # wrong factor (a missing ω, 2π or sign) would be off by O(1).
    for fd, exact in (((q_p - q_m) / (2 * h), dq), ((dq_p - dq_m) / (2 * h), ddq)):
        scale = 1.0 + np.max(np.abs(exact))
        np.testing.assert_allclose(fd, exact, rtol=0.0, atol=1e-6 * scale)


def _square_wave_by_ode(ref: FilteredSquareWave, t_eval: np.ndarray) -> np.ndarray:
    """Integrate x'' = ω²(r − x) − 2ω x' piecewise between jumps; return (x, x', x'') per t."""
    w, half = ref.omega_n, ref.period / 2
    state = np.zeros(2)
    out = np.empty((t_eval.size, 3))
    for k in range(math.ceil(t_eval.max() / half)):
        r = 1.0 if k % 2 == 0 else -1.0
        t0, t1 = k * half, (k + 1) * half
        mask = (t_eval >= t0) & (t_eval < t1)

        def rhs(_t: float, x: np.ndarray, r: float = r) -> np.ndarray:
            return np.array([x[1], w * w * (r - x[0]) - 2 * w * x[1]])

        sol = solve_ivp(
            rhs, (t0, t1), state, method="DOP853", rtol=1e-12, atol=1e-14, max_step=0.01,
            dense_output=True,
        )
        x = sol.sol(t_eval[mask])
        out[mask, 0], out[mask, 1] = x
        out[mask, 2] = w * w * (r - x[0]) - 2 * w * x[1]
        state = sol.y[:, -1]
    return out


@pytest.mark.parametrize(
    ("period", "omega_n", "t_max"),
    # The second case runs for 30 half-periods, so only the newest jumps are summed exactly and
    # the decayed ones are dropped; that truncation must stay invisible.
    [(8.0, 2.0, 40.0), (2.0, 5.0, 30.0), (8.0, 0.3, 40.0)],
)
def test_filtered_square_matches_ode_integration(period: float, omega_n: float, t_max: float):
    amplitude = np.array([0.5, -0.25, 0.1])
    ref = FilteredSquareWave(amplitude=amplitude, period=period, omega_n=omega_n)
    t = np.linspace(0.0, t_max, 2001, endpoint=False)
    q, dq, ddq = ref(t)
    expected = _square_wave_by_ode(ref, t)
    np.testing.assert_allclose(q, HOME_POSE + expected[:, :1] * amplitude, rtol=0, atol=1e-8)
    np.testing.assert_allclose(dq, expected[:, 1:2] * amplitude, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ddq, expected[:, 2:3] * amplitude, rtol=0, atol=1e-8)


def test_filtered_square_start_and_first_plateau() -> None:
    ref = FilteredSquareWave()
    q, dq, ddq = ref(0.0)
    np.testing.assert_array_equal(q, HOME_POSE)
    np.testing.assert_array_equal(dq, np.zeros(3))
    # The jump of height A at t = 0 hits the filter: ddq_des(0) = A ω_n² = 2 rad/s².
    np.testing.assert_allclose(ddq, np.full(3, 2.0), rtol=1e-15)
    # At rest before the start.
    q, dq, ddq = ref(np.array([-5.0, -1e-9]))
    np.testing.assert_array_equal(q, np.broadcast_to(HOME_POSE, (2, 3)))
    np.testing.assert_array_equal(dq, 0.0)
    np.testing.assert_array_equal(ddq, 0.0)
    # Just before the first fall: the step response at ω_n τ = 8.
    q, _, _ = ref(4.0 - 1e-12)
    np.testing.assert_allclose(q, HOME_POSE + 0.5 * (1 - 9 * math.exp(-8)), rtol=0, atol=1e-12)
    # The fall of height −2A switches ddq_des by −2A ω_n² = −4 rad/s².
    _, _, before = ref(4.0 - 1e-12)
    _, _, after = ref(4.0)
    np.testing.assert_allclose(after - before, np.full(3, -4.0), rtol=0, atol=1e-9)


def test_filtered_square_long_run_is_antiperiodic() -> None:
    # Long after the start the transient is gone: q_des(t + T/2) − home = −(q_des(t) − home).
    ref = FilteredSquareWave()
    t = 1000.0 + np.linspace(0.0, 4.0, 50)
    q0, dq0, ddq0 = ref(t)
    q1, dq1, ddq1 = ref(t + 4.0)
    np.testing.assert_allclose(q1 - HOME_POSE, -(q0 - HOME_POSE), rtol=0, atol=1e-12)
    np.testing.assert_allclose(dq1, -dq0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ddq1, -ddq0, rtol=0, atol=1e-11)


def test_filtered_square_zero_amplitude_joint_stays_home() -> None:
    ref = FilteredSquareWave(joints_amplitude=[0.5, 0.0, 0.2])
    q, dq, ddq = ref(np.linspace(0.0, 20.0, 101))
    np.testing.assert_array_equal(q[:, 1], HOME_POSE[1])
    np.testing.assert_array_equal(dq[:, 1], 0.0)
    np.testing.assert_array_equal(ddq[:, 1], 0.0)
    np.testing.assert_allclose(q[-1, 2] - HOME_POSE[2], 0.4 * (q[-1, 0] - HOME_POSE[0]))
    assert ref.describe()["amplitude"] == [0.5, 0.0, 0.2]


def test_sinusoid_values() -> None:
    ref = Sinusoid(amplitude=0.2, frequency_hz=0.5, phase=[0.0, math.pi / 2, 0.0])
    q, dq, ddq = ref(0.5)  # 2π f t = π/2
    np.testing.assert_allclose(q - HOME_POSE, [0.2, 0.0, 0.2], atol=1e-15)
    np.testing.assert_allclose(dq, [0.0, -0.2 * math.pi, 0.0], atol=1e-15)
    np.testing.assert_allclose(ddq, [-0.2 * math.pi**2, 0.0, -0.2 * math.pi**2], atol=1e-15)


def test_quintic_boundaries_and_peak_velocity() -> None:
    start, goal, duration = np.array([0.1, 0.2, 0.5]), np.array([0.3, -0.4, 1.0]), 1.5
    ref = QuinticMove(start, goal, duration)
    for t, pose in ((-1.0, start), (0.0, start), (duration, goal), (duration + 3.0, goal)):
        q, dq, ddq = ref(t)
        np.testing.assert_array_equal(q, pose)
        np.testing.assert_array_equal(dq, 0.0)
        np.testing.assert_array_equal(ddq, 0.0)
    peak = 15 / 8 * (goal - start) / duration
    np.testing.assert_allclose(ref(duration / 2)[1], peak, rtol=1e-14)
    _, dq, ddq = ref(np.linspace(0.0, duration, 1001))
    np.testing.assert_allclose(np.max(np.abs(dq), axis=0), np.abs(peak), rtol=1e-12)
    # The accelerating and braking halves are mirror images: peak |ddq| = 10/√3 |Δ|/D².
    np.testing.assert_allclose(
        np.max(np.abs(ddq), axis=0), 10 / math.sqrt(3) * np.abs(goal - start) / duration**2,
        rtol=1e-5,
    )


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("t", [1.25, 3, np.float64(0.5), np.array(2.0), np.zeros((5, 7))])
def test_output_shapes_and_dtype(name: str, t: float | np.ndarray) -> None:
    outputs = CASES[name](t)
    assert len(outputs) == 3
    for out in outputs:
        assert out.shape == np.shape(t) + (3,)
        assert out.dtype == np.float64


@pytest.mark.parametrize("name", list(CASES))
def test_describe_round_trip(name: str) -> None:
    ref = CASES[name]
    description = json.loads(json.dumps(ref.describe()))
    assert description["kind"] == ref.kind
    rebuilt = make_reference(**description)
    assert type(rebuilt) is type(ref)
    assert rebuilt.describe() == ref.describe()
    assert rebuilt.period_hint == ref.period_hint
    t = np.linspace(-1.0, 25.0, 301)
    for a, b in zip(ref(t), rebuilt(t), strict=True):
        np.testing.assert_array_equal(a, b)


def test_period_hints() -> None:
    assert FilteredSquareWave(period=6.0).period_hint == 6.0
    assert Sinusoid(0.1, [2.0, 0.5, 1.0]).period_hint == 2.0
    assert QuinticMove(0.0, 1.0, 3.0).period_hint == 3.0
    assert SetPoint().period_hint is None


def test_factories() -> None:
    assert set(REFERENCE_KINDS) == {"filtered_square", "sinusoid", "quintic", "setpoint"}
    default = FilteredSquareWave().describe()
    assert make_reference().describe() == default
    assert as_reference(None).describe() == default
    assert as_reference("filtered_square").describe() == default
    assert as_reference({"kind": "setpoint"}).describe() == SetPoint().describe()
    ref = CASES["quintic"]
    assert as_reference(ref) is ref
    assert make_reference(ref) is ref
    assert as_reference(ref.describe()).describe() == ref.describe()
    with pytest.raises(TypeError, match="spec"):
        as_reference(42)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kind", "params", "name"),
    [
        ("filtered_square", {"period": 0.0}, "period"),
        ("filtered_square", {"period": -8.0}, "period"),
        ("filtered_square", {"period": math.inf}, "period"),
        ("filtered_square", {"period": [8.0, 8.0, 8.0]}, "period"),
        ("filtered_square", {"omega_n": 0.0}, "omega_n"),
        ("filtered_square", {"omega_n": math.nan}, "omega_n"),
        ("filtered_square", {"amplitude": [0.5, 0.5]}, "amplitude"),
        ("filtered_square", {"amplitude": math.nan}, "amplitude"),
        ("filtered_square", {"amplitude": "0.5"}, "amplitude"),
        ("filtered_square", {"amplitude": True}, "amplitude"),
        ("filtered_square", {"home": [[0.0, 0.0, 0.5]]}, "home"),
        ("filtered_square", {"joints_amplitude": 0.5}, "joints_amplitude"),
        ("filtered_square", {"amplitdue": 0.5}, "amplitdue"),
        ("sinusoid", {"amplitude": 0.1, "frequency_hz": 0.0}, "frequency_hz"),
        ("sinusoid", {"amplitude": 0.1, "frequency_hz": [1.0, -1.0, 1.0]}, "frequency_hz"),
        ("sinusoid", {"amplitude": 0.1, "frequency_hz": 1.0, "phase": math.inf}, "phase"),
        ("sinusoid", {"amplitude": 0.1}, "frequency_hz"),
        ("quintic", {"start": 0.0, "goal": 1.0, "duration": 0.0}, "duration"),
        ("quintic", {"start": np.zeros(4), "goal": 1.0, "duration": 1.0}, "start"),
        ("quintic", {"start": 0.0, "goal": [1.0, math.nan, 0.0], "duration": 1.0}, "goal"),
        ("quintic", {"start": 0.0, "goal": 1.0}, "duration"),
        ("setpoint", {"position": None}, "position"),
        ("square", {}, "kind"),
    ],
)
def test_invalid_inputs_name_the_argument(kind: str, params: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        make_reference(kind, **params)


def test_unknown_kind_lists_accepted_names() -> None:
    with pytest.raises(ValueError, match="kind") as info:
        make_reference("square")
    for accepted in REFERENCE_KINDS:
        assert accepted in str(info.value)
    with pytest.raises(ValueError, match="params"):
        make_reference(SetPoint(), position=0.0)
