"""Tests of the native vector env (``phantom_mmac.envs.vector``): bit-for-bit equality with single
envs (including autoreset), Gymnasium's info-mask convention and input validation.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import phantom_mmac  # noqa: F401  (registers the ids)
from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.envs.tracking import PhantomTrackingEnv
from phantom_mmac.envs.vector import PhantomTrackingVectorEnv

N = 5
DURATION = 0.05  # 10 steps of 5 ms
N_STEPS = 25  # two full episodes and a bit, so two autoresets happen
TAU_MAX = np.array([0.380, 0.320, 0.320])
INFO_KEYS = ("q", "dq", "tau", "theta", "tracking_error", "t")


def _make_vec(env_id: str, n: int = N, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def _actions(seed: int) -> np.ndarray:
    """Per-env random torques (N_STEPS, N, 3), up to 1.2 τ_max so saturation is exercised."""
    return np.random.default_rng(seed).uniform(-1.2, 1.2, size=(N_STEPS, N, 3)) * TAU_MAX


def _assert_info_row(vec_info: dict, i: int, single_info: dict, keys=INFO_KEYS) -> None:
    for key in keys:
        np.testing.assert_array_equal(vec_info[key][i], single_info[key], err_msg=key)


CASES = [
    ("PhantomTracking-v1", {}, None),
    ("PhantomTrackingRandomized-v1", {}, None),
    ("PhantomTracking-v1", {"encoder_noise": 2.0}, None),
    ("PhantomTrackingRandomized-v1", {"encoder_noise": 1.5}, {"delay": 1, "payload": 0.02}),
    # a reference given as a dict: each autoreset builds a new reference object (and table)
    (
        "PhantomTracking-v1",
        {},
        {"reference": {"kind": "sinusoid", "amplitude": 0.2, "frequency_hz": 2.0}},
    ),  # fmt: skip
]


@pytest.mark.parametrize(("env_id", "kwargs", "options"), CASES)
def test_next_step_autoreset_matches_single_envs(env_id, kwargs, options) -> None:
    seed = 1000
    vec = _make_vec(env_id, duration=DURATION, autoreset_mode="next_step", **kwargs)
    assert vec.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    singles = [gym.make(env_id, duration=DURATION, **kwargs).unwrapped for _ in range(N)]

    obs, info = vec.reset(seed=seed, options=options)
    assert obs.shape == (N, 12)
    for i, env in enumerate(singles):
        o, inf = env.reset(seed=seed + i, options=options)
        np.testing.assert_array_equal(obs[i], o)
        _assert_info_row(info, i, inf)
    # the envs really differ (different seeds → different noise or plants), else the test is weak
    if kwargs.get("encoder_noise") or "Randomized" in env_id:
        assert len({tuple(np.concatenate([obs[i], info["theta"][i]])) for i in range(N)}) == N

    needs_reset = [False] * N
    resets_seen, truncations_seen = 0, 0
    for k, action in enumerate(_actions(seed)):
        obs, reward, terminated, truncated, info = vec.step(action)
        for i, env in enumerate(singles):
            if needs_reset[i]:
                # NEXT_STEP: this step only resets env i; the action is ignored
                o, inf = env.reset(options=options)
                r, term, trunc = 0.0, False, False
                keys = INFO_KEYS
                resets_seen += 1
            else:
                o, r, term, trunc, inf = env.step(action[i])
                keys = INFO_KEYS + ("tracking_cost", "torque_cost")
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {k} env {i}")
            assert reward[i] == r
            assert bool(terminated[i]) == term and bool(truncated[i]) == trunc
            _assert_info_row(info, i, inf, keys)
            needs_reset[i] = term or trunc
            truncations_seen += trunc
    # episodes end at steps 10 and 21 (1-based), the resets come at steps 11 and 22
    assert truncations_seen == 2 * N and resets_seen == 2 * N
    assert not terminated.any()


def _same_step_vec(env_id="PhantomTracking-v1", **kwargs):
    return _make_vec(env_id, duration=DURATION, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)


def _check_same_step(vec, env_id="PhantomTracking-v1", **kwargs) -> None:
    seed = 77
    singles = [gym.make(env_id, duration=DURATION, **kwargs).unwrapped for _ in range(N)]
    obs, _ = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=seed + i)[0])
    ends = 0
    for action in _actions(seed):
        obs, reward, terminated, truncated, info = vec.step(action)
        for i, env in enumerate(singles):
            o, r, term, trunc, inf = env.step(action[i])
            assert reward[i] == r
            assert bool(truncated[i]) == trunc and bool(terminated[i]) == term
            if term or trunc:
                ends += 1
                # the last observation of the episode is kept, the reset one is returned
                assert info["_final_obs"][i]
                np.testing.assert_array_equal(info["final_obs"][i], o)
                assert info["_final_info"][i] and info["final_info"]["_q"][i]
                for key in ("q", "dq", "tau", "theta"):
                    np.testing.assert_array_equal(info["final_info"][key][i], inf[key])
                o, inf = env.reset()
                _assert_info_row(info, i, inf)
            else:
                if "_final_obs" in info:
                    assert not info["_final_obs"][i]
                _assert_info_row(info, i, inf)
            np.testing.assert_array_equal(obs[i], o)
    assert ends == 2 * N  # episodes end at steps 10 and 20


def test_same_step_autoreset_matches_single_envs() -> None:
    _check_same_step(_same_step_vec())


@pytest.mark.parametrize(
    ("name", "mode"),
    [
        ("same_step", AutoresetMode.SAME_STEP),
        ("next_step", AutoresetMode.NEXT_STEP),
        ("disabled", AutoresetMode.DISABLED),
    ],
)
def test_autoreset_mode_accepts_documented_strings(name: str, mode: AutoresetMode) -> None:
    vec = _make_vec("PhantomTracking-v1", duration=DURATION, autoreset_mode=name)
    assert vec.metadata["autoreset_mode"] is mode
    assert vec.unwrapped.autoreset_mode is mode


def test_default_autoreset_is_same_step_and_unknown_modes_are_refused() -> None:
    assert _make_vec("PhantomTracking-v1").unwrapped.autoreset_mode is AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="autoreset_mode"):
        PhantomTrackingVectorEnv(2, autoreset_mode="bogus")


@pytest.mark.parametrize("noise", [0.0, 0.7])
def test_disabled_autoreset_resets_only_the_masked_envs(noise: float) -> None:
    """DISABLED: step never resets; reset(options={"reset_mask": m}) restarts the envs of m
    exactly as single envs restart, while the others' episodes go on untouched: they return
    their last observation, and with encoder noise nothing is drawn from their streams."""
    seed = 31
    kwargs = {"duration": DURATION, "encoder_noise": noise}
    vec = _make_vec("PhantomTrackingRandomized-v1", autoreset_mode="disabled", **kwargs)
    singles = [gym.make("PhantomTrackingRandomized-v1", **kwargs).unwrapped for _ in range(N)]
    obs, _ = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=seed + i)[0])
    actions = _actions(seed)
    early = np.arange(N) < 2  # envs 0, 1 are restarted after 4 steps, the others run on
    for k in range(14):
        if k == 4:
            last = obs.copy()
            obs, _ = vec.reset(options={"reset_mask": early})
            for i in np.flatnonzero(early):
                np.testing.assert_array_equal(obs[i], singles[i].reset()[0])
            np.testing.assert_array_equal(obs[~early], last[~early])
        if k == 10:  # envs 2… ended at step 10 and must be reset before stepping on
            with pytest.raises(RuntimeError, match="reset_mask"):
                vec.step(actions[k])
            obs, _ = vec.reset(options={"reset_mask": ~early})
            for i in np.flatnonzero(~early):
                np.testing.assert_array_equal(obs[i], singles[i].reset()[0])
        obs, reward, terminated, truncated, _ = vec.step(actions[k])
        for i, env in enumerate(singles):
            o, r, term, trunc, _ = env.step(actions[k, i])
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {k} env {i}")
            assert reward[i] == r and bool(truncated[i]) == trunc
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": [True, False]})


def test_step_before_reset_is_a_clear_error() -> None:
    with pytest.raises(RuntimeError, match="before reset"):
        PhantomTrackingVectorEnv(2).step(np.zeros((2, 3)))
    with pytest.raises(RuntimeError, match="before reset"):
        PhantomTrackingEnv().step(np.zeros(3))


def test_list_of_seeds_equals_int_seed() -> None:
    a = _make_vec("PhantomTrackingRandomized-v1", encoder_noise=1.0)
    b = _make_vec("PhantomTrackingRandomized-v1", encoder_noise=1.0)
    oa, ia = a.reset(seed=5)
    ob, ib = b.reset(seed=[5 + i for i in range(N)])
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ia["theta"], ib["theta"])
    with pytest.raises(ValueError, match="seed"):
        a.reset(seed=[1, 2])


# --------------------------------------------------------------------------------------
# Info masks
# --------------------------------------------------------------------------------------
def _assert_masks(info: dict) -> None:
    for key in [k for k in info if not k.startswith("_")]:
        assert "_" + key in info, key
        mask = info["_" + key]
        assert mask.dtype == bool and mask.shape == (N,), key


def test_info_masks_every_key_including_termination() -> None:
    vec = _make_vec("PhantomTracking-v1", autoreset_mode="next_step")
    _, info = vec.reset(seed=0, options={"theta": NOMINAL_THETA * 1e-3})
    _assert_masks(info)
    assert set(INFO_KEYS) <= set(info)
    action = np.zeros((N, 3))
    action[1] = TAU_MAX  # only env 1 runs away (tiny inertia, full torque)
    obs, reward, terminated, truncated, info = vec.step(action)
    _assert_masks(info)
    np.testing.assert_array_equal(terminated, [False, True, False, False, False])
    assert info["termination_reason"][1] in {"runaway_speed", "joint_limit_exceeded"}
    np.testing.assert_array_equal(info["_termination_reason"], terminated)
    assert info["_q"].all() and {"tracking_cost", "torque_cost"} <= set(info)
    # next step: env 1 is reset (reward 0, at rest on the reference), the others go on
    obs, reward, terminated, truncated, info = vec.step(np.zeros((N, 3)))
    _assert_masks(info)
    assert reward[1] == 0.0 and not terminated[1]
    np.testing.assert_array_equal(info["dq"][1], 0.0)
    np.testing.assert_array_equal(info["theta"][1], NOMINAL_THETA * 1e-3)  # options persist


# --------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "action",
    [
        np.zeros((N, 2)),
        np.zeros(3),
        np.zeros((N - 1, 3)),
        np.zeros((N, 3, 1)),
        np.where(np.eye(N, 3) > 0, np.nan, 0.0),
        np.full((N, 3), np.inf),
    ],
    ids=["(N,2)", "(3,)", "(N-1,3)", "(N,3,1)", "nan", "inf"],
)
def test_bad_actions_raise(action) -> None:
    vec = _make_vec("PhantomTracking-v1")
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        vec.step(action)


@pytest.mark.parametrize("num_envs", [0, -1, 2.5])
def test_bad_num_envs_raises(num_envs) -> None:
    with pytest.raises(ValueError, match="num_envs"):
        PhantomTrackingVectorEnv(num_envs)
    if num_envs == 0:
        with pytest.raises(ValueError, match="num_envs"):
            _make_vec("PhantomTracking-v1", n=0)


def test_vector_env_rejects_bad_kwargs_like_single_env() -> None:
    for kwargs, key in (({"bogus": 1}, "bogus"), ({"dt": 0.0}, "dt")):
        with pytest.raises(ValueError, match=key):
            PhantomTrackingVectorEnv(2, **kwargs)
        with pytest.raises(ValueError, match=key):
            PhantomTrackingEnv(**kwargs)


def test_a_partial_reset_that_turns_noise_on_draws_each_stream_once() -> None:
    """A partial reset whose options give the reset envs encoder noise (none before): their
    first observations and the steps after are those of single envs reset with the same
    options (the vector env reads each reset env's encoders once), the others' unchanged."""
    seed, noisy = 37, {"encoder_noise": 0.7}
    vec = _make_vec("PhantomTrackingRandomized-v1", duration=DURATION, autoreset_mode="disabled")
    singles = [
        gym.make("PhantomTrackingRandomized-v1", duration=DURATION).unwrapped for _ in range(N)
    ]
    vec.reset(seed=seed)
    for i, env in enumerate(singles):
        env.reset(seed=seed + i)
    actions = _actions(seed)
    early = np.arange(N) < 2
    for k in range(8):
        if k == 3:
            obs, _ = vec.reset(options={"reset_mask": early, **noisy})
            for i in np.flatnonzero(early):
                np.testing.assert_array_equal(obs[i], singles[i].reset(options=noisy)[0])
        obs, reward, *_ = vec.step(actions[k])
        for i, env in enumerate(singles):
            o, r, *_ = env.step(actions[k, i])
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {k} env {i}")
            assert reward[i] == r
