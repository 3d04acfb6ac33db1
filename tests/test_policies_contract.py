"""policies.contract.check_policy: each rule caught by a policy that breaks it, and the
shipped controllers keeping every rule."""

from __future__ import annotations

import numpy as np
import pytest

from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.envs.observation import Q_DES, Q_ENC
from phantom_mmac.policies import POLICY_NAMES, make_policy
from phantom_mmac.policies.contract import PolicyContractError, check_policy

STEPS = 20  # 0.1 s episodes: every rule shows within a few steps


class Spring:
    """A stateless P controller: keeps every rule."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        return -0.5 * (obs[..., Q_ENC] - obs[..., Q_DES]), state


class Integrating(Spring):
    """PI, with its integral re-initialised where ``episode_start`` is true."""

    def __init__(self):
        self.integral = None

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        e = np.atleast_2d(obs)[:, Q_ENC] - np.atleast_2d(obs)[:, Q_DES]
        if self.integral is None or self.integral.shape != e.shape:
            self.integral = np.zeros_like(e)
        self.integral[np.asarray(episode_start, dtype=bool)] = 0.0
        self.integral += e
        tau = -0.5 * e - 0.1 * self.integral
        return (tau[0] if np.ndim(obs) == 1 else tau), state


class ForgetsNothing(Integrating):
    """The same, but its integral carries over from one episode into the next."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return super().predict(obs, state, np.zeros_like(episode_start), deterministic)


class Raises(Spring):
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        raise RuntimeError("the plug-in broke")


class BareAction(Spring):
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return super().predict(obs)[0]


class TwoJoints(Spring):
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        tau, _ = super().predict(obs)
        return tau[..., :2], state


class AlwaysBatched(Spring):
    """(1, 3) for a single observation (12,)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return super().predict(np.atleast_2d(obs))


class NaNLater(Integrating):
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        tau, state = super().predict(obs, state, episode_start)
        self.calls = getattr(self, "calls", 0) + 1
        if self.calls == 6:  # step 5 of the first episode
            tau[-1, 1] = np.nan
        return tau, state


class Recurrent(Spring):
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        tau, _ = super().predict(obs)
        return tau, np.zeros((1, 4))


class Noisy(Spring):
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        tau, state = super().predict(obs)
        return tau + 1e-3 * np.random.standard_normal(tau.shape), state  # noqa: NPY002


class BatchCoupled(Spring):
    """Each env's torque leans on the batch's mean angle: a batch is not n single envs."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        tau, state = super().predict(obs)
        return tau + 0.1 * np.atleast_2d(obs)[:, Q_ENC].mean(axis=0), state


@pytest.mark.parametrize(
    ("policy", "check", "words"),
    [
        (object(), "predict", "expected a policy with predict() or a factory"),
        (lambda: object(), "predict", "the factory returned a object, which has no predict()"),
        (Raises(), "predict", "predict raised RuntimeError at step 0 of episode 1: the plug-in"),
        (BareAction(), "predict", "must return (action, state), got ndarray"),
        (TwoJoints(), "shape", "obs (3, 12) gave an action of shape (3, 2), expected (3, 3)"),
        (AlwaysBatched(), "shape", "obs (12,) gave an action of shape (1, 3), expected (3,)"),
        (NaNLater(), "finite", "the torque of env 2 at step 5 of episode 1 is not finite"),
        (Recurrent(), "state", "predict returned a state (ndarray) at step 0 of episode 1"),
        (Noisy(), "deterministic", "two fresh copies on the same observations: env 0's torque"),
        (ForgetsNothing(), "episode_start", "episode 2 (restarted by episode_start) against"),
        (BatchCoupled(), "batch", "a batch of 3 against each env alone: env "),
    ],
)
def test_a_broken_rule_is_named(policy, check, words):
    with pytest.raises(PolicyContractError) as caught:
        check_policy(policy, steps=STEPS)
    assert caught.value.check == check
    assert str(caught.value).startswith(f"{check}: ")
    assert words in str(caught.value)
    assert isinstance(caught.value, ValueError)


def test_state_from_before_the_check_is_caught():
    """An object used before, that ignores episode_start, differs from its fresh copies from
    the first episode on (its copies are made of it as it was, used)."""
    used = ForgetsNothing()
    used.predict(np.ones((3, 12)), episode_start=np.ones(3, dtype=bool))
    # the copies carry the same integral: deterministic, but episode 2 shows the leak
    with pytest.raises(PolicyContractError, match="^episode_start: episode 2"):
        check_policy(used, steps=STEPS)


def test_a_difference_below_the_tolerance_passes_and_above_fails():
    class Tiny(BatchCoupled):
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            tau, state = Spring.predict(self, obs)
            return tau + 1e-13 * np.atleast_2d(np.asarray(obs))[:, Q_ENC].mean(axis=0), state

    check_policy(Tiny(), steps=STEPS)  # 1e-13 N·m < atol
    with pytest.raises(PolicyContractError, match="^batch: "):
        check_policy(Tiny(), steps=STEPS, rtol=0.0, atol=0.0)


@pytest.mark.parametrize("policy", [Spring(), Integrating(), Integrating])
def test_well_behaved_policies_pass_as_objects_and_factories(policy):
    check_policy(policy, steps=STEPS)
    check_policy(policy, n_envs=2, steps=STEPS, seed=5)
    check_policy(
        policy, "PhantomTracking-v1", steps=STEPS, env_kwargs={"initial_state_noise": 0.01}
    )


def test_identical_envs_would_make_the_batch_check_vacuous():
    with pytest.raises(ValueError, match="envs of PhantomTracking-v1 played identical episodes"):
        check_policy(Spring(), "PhantomTracking-v1", steps=STEPS)


def test_a_policy_that_cannot_be_copied_needs_a_factory():
    class Uncopyable(Spring):
        def __deepcopy__(self, memo):
            raise TypeError("holds a device handle")

    with pytest.raises(PolicyContractError, match="^predict: cannot copy the policy .*factory"):
        check_policy(Uncopyable(), steps=STEPS)
    check_policy(Uncopyable, steps=STEPS)  # the class is its own factory


@pytest.mark.parametrize("name", POLICY_NAMES)
def test_the_shipped_controllers_keep_the_contract(name):
    extra = {"theta": NOMINAL_THETA} if name == "computed_torque" else {}
    check_policy(lambda: make_policy(name, **extra), steps=STEPS)
