"""The Policy interface of the fixed controllers: shapes, batching, resets, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import phantom_mmac  # noqa: F401  (registers the env ids)
from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.policies import POLICY_NAMES, TAU_LIMITS, make_policy
from phantom_mmac.policies.candidates import CandidateGrid, CandidateList
from phantom_mmac.policies.registry import ACCEPTED_OVERRIDES

DT = 0.005
DIAGNOSTIC_SHAPES = {
    "theta_hat": (8,),
    "active_candidate": (),
    "switch_count": (),
    "theta_ls": (8,),
    "delta_w": (),
    "theta_ls_since": (),
    "dq_hat": (3,),
}


def build(name: str, **overrides) -> object:
    if name == "computed_torque":
        overrides.setdefault("theta", NOMINAL_THETA)
    if name.startswith("mm_instant"):
        # Random short sequences: let the gate open early so that Alg. 2's reset path runs.
        overrides.setdefault("gate", "wellposed")
    return make_policy(name, **overrides)


def observation_sequences(n: int, steps: int, seed: int) -> np.ndarray:
    """Smooth random motions ``(steps, n, 12)``: per joint a sinusoid of random amplitude,
    frequency and phase as the reference, and the measured angle off it by a slower sinusoid,
    quantized like the encoders. Different in every env, rich enough to excite all θ."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None, None] * DT
    amp, omega, phase = (rng.uniform(lo, hi, (1, n, 3)) for lo, hi in ((0.1, 0.5), (1, 6), (0, 6)))
    home = np.array([0.0, 0.0, 0.5])
    q_des = home + amp * np.sin(omega * t + phase)
    dq_des = amp * omega * np.cos(omega * t + phase)
    ddq_des = -amp * omega**2 * np.sin(omega * t + phase)
    off = rng.uniform(0.005, 0.05, (1, n, 3)) * np.sin(0.5 * omega * t + 2 * phase)
    q_enc = np.round((q_des + off) / 1.37e-4) * 1.37e-4
    return np.concatenate([q_enc, q_des, dq_des, ddq_des], axis=-1)


@pytest.mark.parametrize("name", POLICY_NAMES)
def test_batched_equals_single_envs(name):
    """One batched policy over 4 envs gives exactly what 4 single-env policies give."""
    obs = observation_sequences(4, 240, seed=1)
    batched = build(name)
    singles = [build(name) for _ in range(4)]
    for k in range(obs.shape[0]):
        action, state = batched.predict(obs[k])
        assert state is None and action.shape == (4, 3) and action.dtype == np.float64
        diag = batched.diagnostics()
        for i, single in enumerate(singles):
            a_i, _ = single.predict(obs[k, i])
            assert a_i.shape == (3,)
            np.testing.assert_allclose(action[i], a_i, rtol=1e-12, atol=1e-15)
            d_i = single.diagnostics()
            for key, value in diag.items():
                np.testing.assert_allclose(value[i], d_i[key][0], rtol=1e-12, atol=1e-15)
    for i, single in enumerate(singles):
        assert batched.switch_times(i) == single.switch_times(0)
    if name.startswith("mm_"):
        assert diag["switch_count"].sum() > 0, "the sequences should make the supervisor switch"


@pytest.mark.parametrize("name", POLICY_NAMES)
def test_diagnostics_keys_and_shapes(name):
    policy = build(name)
    policy.predict(observation_sequences(5, 1, seed=2)[0])
    diag = policy.diagnostics()
    assert set(diag) == set(DIAGNOSTIC_SHAPES)
    for key, shape in DIAGNOSTIC_SHAPES.items():
        assert diag[key].shape == (5, *shape), key
    assert diag["active_candidate"].dtype == np.int64
    assert diag["switch_count"].dtype == np.int64
    has_theta = name != "pd"
    assert np.all(np.isfinite(diag["theta_hat"])) == has_theta
    if name in ("cac", "cac_ofb") or name.startswith("mm_"):
        np.testing.assert_array_equal(diag["theta_hat"], 0.0)  # θ̂(0) = 0 by default
    if name == "computed_torque":
        np.testing.assert_array_equal(diag["theta_hat"], np.broadcast_to(NOMINAL_THETA, (5, 8)))


@pytest.mark.parametrize("name", ["cac_ofb", "mm_instant", "mm_prerouted"])
def test_episode_start_resets_exactly_one_env(name):
    """After episode_start[1], env 1 behaves as a fresh policy; envs 0 and 2 are untouched."""
    obs = observation_sequences(3, 300, seed=3)
    policy, control = build(name), build(name)
    for k in range(200):
        policy.predict(obs[k])
        control.predict(obs[k])
    fresh = build(name)
    start = np.array([False, True, False])
    for k in range(200, 300):
        action, _ = policy.predict(obs[k], episode_start=start if k == 200 else None)
        a_control, _ = control.predict(obs[k])
        a_fresh, _ = fresh.predict(obs[k, 1])
        diag, d_control, d_fresh = policy.diagnostics(), control.diagnostics(), fresh.diagnostics()
        np.testing.assert_array_equal(action[[0, 2]], a_control[[0, 2]])
        np.testing.assert_allclose(action[1], a_fresh, rtol=1e-12, atol=1e-15)
        for key in diag:
            np.testing.assert_array_equal(diag[key][[0, 2]], d_control[key][[0, 2]])
            np.testing.assert_allclose(diag[key][1], d_fresh[key][0], rtol=1e-12, atol=1e-15)
    assert policy.switch_times(1) == fresh.switch_times(0)
    assert policy.switch_times(0) == control.switch_times(0)


def test_first_call_and_batch_size_change_start_all_envs():
    obs = observation_sequences(2, 30, seed=4)
    policy = build("cac")
    for k in range(30):
        policy.predict(obs[k])
    fresh = build("cac")
    # A new batch size re-allocates: every env starts afresh, without episode_start.
    a3, _ = policy.predict(np.concatenate([obs[0], obs[0, :1]]))
    b3, _ = fresh.predict(np.concatenate([obs[0], obs[0, :1]]))
    np.testing.assert_array_equal(a3, b3)
    policy.reset()
    assert policy.n_envs is None
    a1, _ = policy.predict(obs[0, 0], episode_start=True)  # a scalar episode_start is allowed
    b1, _ = build("cac").predict(obs[0, 0])
    np.testing.assert_array_equal(a1, b1)


@pytest.mark.parametrize(
    "observation, match",
    [
        (np.zeros(11), "observation"),
        (np.zeros((2, 13)), "observation"),
        (np.zeros((0, 12)), "observation"),
        (np.zeros((2, 3, 12)), "observation"),
        (np.full(12, np.nan), "observation"),
        (np.r_[np.zeros(11), np.inf], "observation"),
        (["a"] * 12, "observation"),
    ],
)
def test_bad_observation_raises(observation, match):
    with pytest.raises(ValueError, match=match):
        build("cac").predict(observation)


@pytest.mark.parametrize("episode_start", [np.ones(3, bool), np.ones((2, 1), bool), [0, 2], "x"])
def test_bad_episode_start_raises(episode_start):
    with pytest.raises(ValueError, match="episode_start"):
        build("pd").predict(np.zeros((2, 12)), episode_start=episode_start)


def test_diagnostics_before_predict_and_bad_env_index():
    policy = build("mm_instant")
    with pytest.raises(RuntimeError):
        policy.diagnostics()
    policy.predict(np.zeros((2, 12)))
    for bad in (-1, 2, 1.0, True):
        with pytest.raises(ValueError, match="env index"):
            policy.switch_times(bad)


def test_make_policy_names_and_unknown_keys():
    assert set(POLICY_NAMES) == set(ACCEPTED_OVERRIDES)
    with pytest.raises(ValueError, match="unknown policy name 'ppo'.*mm_instant"):
        make_policy("ppo")
    with pytest.raises(ValueError, match=r"unknown override\(s\) \['gain'\].*accepted.*'kp'"):
        make_policy("cac", gain=1.0)
    with pytest.raises(ValueError, match="dwell"):  # pd has no dwell: unknown there
        make_policy("pd", dwell=0.1)
    with pytest.raises(ValueError, match="theta"):
        make_policy("computed_torque")
    with pytest.raises(ValueError, match="dt"):
        make_policy("cac", dt=0.0)


SPD_FAIL = np.diag([1.0, -1.0, 1.0])


@pytest.mark.parametrize(
    "name, overrides, match",
    [
        ("cac", {"kp": SPD_FAIL}, "kp"),
        ("cac", {"kd": np.array([[1.0, 2.0, 0], [2.0, 1.0, 0], [0, 0, 1.0]])}, "kd"),
        ("pd", {"kp": np.array([[1.0, 0.1, 0], [0.0, 1.0, 0], [0, 0, 1.0]])}, "kp.*symmetric"),
        ("cac", {"kp": np.ones(4)}, "kp"),
        ("cac", {"gamma": 0.0}, "gamma"),
        ("cac", {"gamma": -np.ones(8)}, "gamma"),
        ("cac", {"gamma": np.full(8, np.nan)}, "gamma"),
        ("cac", {"lambda0": 0.0}, "lambda0"),
        ("cac", {"theta0": np.ones(7)}, "theta0"),
        ("cac", {"theta0": np.full(8, 10.0)}, "theta0"),
        ("cac", {"theta_bounds": np.zeros(8)}, "theta_bounds"),
        ("cac", {"velocity": "kalman"}, "velocity"),
        ("cac", {"epsilon": 0.05}, "epsilon"),  # only with the observer
        ("cac_ofb", {"epsilon": 0.0}, "epsilon"),
        ("cac_ofb", {"epsilon": -0.05}, "epsilon"),
        ("cac_ofb", {"h1": 0.0}, "h1"),
        ("cac_ofb", {"discretization": "rk4"}, "discretization"),
        ("mm_instant", {"dwell": -0.001}, "dwell"),
        ("mm_prerouted_ofb", {"dwell": -1.0}, "dwell"),
        ("mm_instant", {"candidates": np.zeros((0, 8))}, "candidates"),
        ("mm_instant", {"candidates": [np.array([1.0, 0.0])] + [np.zeros(1)] * 7}, "candidates"),
        ("mm_instant", {"candidates": [np.array([])] * 8}, "candidates"),
        ("mm_instant", {"candidates": np.zeros((3, 7))}, "candidates"),
        ("mm_instant", {"grid_count": 1}, "grid_count"),
        ("mm_instant", {"grid_count": 5, "candidates": np.zeros((1, 8))}, "candidates"),
        ("mm_instant", {"prediction_model": "kalman"}, "prediction_model"),
        ("mm_instant", {"prediction_model": "paper", "filter_bandwidth": 5.0}, "filter_bandwidth"),
        ("mm_instant", {"filter_bandwidth": 0.0}, "filter_bandwidth"),
        ("mm_instant", {"forgetting": -0.1}, "forgetting"),
        ("mm_instant", {"gate": "identified", "excitation_threshold": 0.0}, "excitation_threshold"),
        ("mm_instant", {"gate": "identified", "excitation_threshold": 0.2}, "excitation_threshold"),
        ("mm_instant", {"gate": "identified", "excitation_floor": -1.0}, "excitation_floor"),
        ("mm_instant", {"excitation_threshold": 1e-6}, "gate='identified'"),
        ("mm_instant_ofb", {"excitation_floor": 1e-6}, "gate='identified'"),
        ("mm_instant", {"gate": "exact"}, "gate"),
        ("mm_instant", {"gate": None}, "gate"),
        ("mm_instant", {"gamma": np.eye(8) + 0.1 * np.ones((8, 8))}, "gamma"),  # 11⁸ grid
        ("mm_prerouted", {"k_f": -1.0}, "k_f"),
        ("mm_prerouted", {"decay_rate": -1.0}, "decay_rate"),
        ("mm_prerouted", {"candidates": CandidateGrid([np.arange(3.0)] + [[0.0]] * 7)}, "cand"),
        ("computed_torque", {"theta": np.zeros(8)}, "theta"),  # M(q) not positive definite
        ("computed_torque", {"theta": np.ones(3)}, "theta"),
    ],
)
def test_invalid_overrides_raise_naming_them(name, overrides, match):
    with pytest.raises(ValueError, match=match):
        make_policy(name, **overrides)


def test_valid_override_forms_are_accepted():
    theta0 = 0.5 * NOMINAL_THETA
    policy = make_policy(
        "mm_instant",
        kp=[1.0, 1.0, 1.0],
        kd=0.5,
        gamma=0.1,
        theta0=theta0,
        prediction_model="paper",
        candidates=np.stack([NOMINAL_THETA, 2 * NOMINAL_THETA]),
    )
    assert isinstance(policy.supervisor.candidates, CandidateList)
    np.testing.assert_array_equal(policy.law.kp.matrix, np.eye(3))
    np.testing.assert_array_equal(policy.law.gamma.matrix, 0.1 * np.eye(8))
    assert policy.config["prediction_model"] == "paper"
    action, _ = policy.predict(np.zeros(12))
    np.testing.assert_array_equal(policy.diagnostics()["theta_hat"][0], theta0)
    assert np.all(np.isfinite(action))
    grid = make_policy("mm_prerouted", candidates=[np.linspace(-1, 1, 4) * 1e-3] * 8)
    assert grid.supervisor.thetas.shape == (4, 8)  # a grid's diagonal, in order


def test_published_torque_limits_match_the_env():
    """TAU_LIMITS (what a policy may know from the data sheet) are the env's saturation."""
    env = gym.make("PhantomTracking-v1")
    np.testing.assert_array_equal(env.action_space.high, TAU_LIMITS)
    env.close()
