"""mm_robust / mm_robust_ofb (beyond the paper): per-parameter resets on a confidence bound.

The law's defining property is checked against the plant's true θ: wherever the bound
|θ_LS,j − θ_j| ≤ κ σ_j holds, every reset of θ̂_j moves it closer to θ_j. The compiled step
is compared with a NumPy formulation built on the NumPy Algorithm 2 of
``test_policies_reference`` (ξ⁻¹ from ``np.linalg.inv``, the residual from its definition,
the choice from ``argmin``), and batches with envs stepped one at a time.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_policies_interface import observation_sequences
from test_policies_reference import DT, Reference

import phantom_mmac  # noqa: F401  (registers the env ids)
from phantom_mmac.envs.integrator import PARALLEL_MIN_BATCH
from phantom_mmac.policies import _generate_robust_lanes, make_policy, presets
from phantom_mmac.policies.robust import DEFAULT_CONFIDENCE, DEFAULT_CONFIDENCE_OFB


class RobustReference(Reference):
    """The robust law in NumPy on top of the reference's regression (its Alg. 2 resets off)."""

    def __init__(self, ofb: bool, n: int, confidence: float) -> None:
        super().__init__("mm_instant_ofb" if ofb else "mm_instant", n)
        self.kappa = confidence
        self.robust_dwell = self.dwell

    def reset(self, obs: np.ndarray) -> None:
        super().reset(obs)
        self.tau_sq = np.zeros(self.n)
        self.dwell = np.inf  # the reference's own Alg. 2 rule never fires
        self.sigma = np.full((self.n, 8), np.nan)

    def supervise(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ls, dw = super().supervise(q, dq)
        if self.k > 0:  # the rows of this step entered ξ, β: also ∫ τ_dataᵀ τ_data dt
            self.tau_sq = self.tau_sq + DT * np.sum(self.tau_f**2, axis=1)
        self.sigma = np.full((self.n, 8), np.nan)
        for i in np.flatnonzero(np.isfinite(ls[:, 0])):
            rss = max(self.tau_sq[i] - self.beta[i] @ ls[i], 0.0)  # ∫‖τ − Y θ_LS‖² dt
            self.sigma[i] = np.sqrt(rss * np.diag(np.linalg.inv(self.xi[i])))
            if (self.k - self.last[i]) * DT < self.robust_dwell * (1 - 1e-12):
                continue
            h, t = self.theta_hat[i].copy(), ls[i]
            cells, reset = [], False
            for j, v in enumerate(self.grid):
                u = 0.5 * ((v - t[j]) ** 2 - (h[j] - t[j]) ** 2) / self.gamma[j]
                u += self.kappa * self.sigma[i, j] * np.abs(v - h[j]) / self.gamma[j]
                best = int(np.argmin(u))
                if u[best] < 0:
                    self.theta_hat[i, j] = v[best]
                    reset = True
                # The candidate chosen: per parameter the value nearest the target shrunk by
                # κσ_j towards θ̂_j (θ̂_j itself where the shrunk target passes it).
                margin = self.kappa * self.sigma[i, j]
                low, high = t[j] - margin, t[j] + margin
                shrunk = low if low > h[j] else (high if high < h[j] else h[j])
                cells.append(int(np.argmin(np.abs(v - shrunk))))
            if reset:
                index = int(np.ravel_multi_index(cells, [len(v) for v in self.grid]))
                self.count[i] += index != self.active[i]
                self.active[i] = index
                self.last[i] = self.k
        return ls, dw


def closed_loop(name: str, seeds: list[int], steps: int, **overrides) -> dict[str, np.ndarray]:
    """``steps`` of ``name`` on the randomized plants of ``seeds``: observations, torques, θ̂
    before and after each step's reset (two-phase steps), θ_LS, σ, switch counts and the
    plants' θ at the start (a payload step comes at 6–18 s, after the 6 s played here)."""
    env = gym.make_vec(
        "PhantomTrackingRandomized-v1", num_envs=len(seeds), vectorization_mode="vector_entry_point"
    )
    obs, info = env.reset(seed=seeds)
    theta = info["theta"].copy()
    policy = make_policy(name, **overrides)
    keys = ("obs", "tau", "before", "after", "ls", "sigma", "bound", "count")
    rec: dict[str, list] = {k: [] for k in keys}
    for k in range(steps):
        before = policy.law.theta_hat.copy() if k else np.zeros((len(seeds), 8))
        policy.prepare(obs, episode_start=k == 0)
        sup = policy.supervisor
        rec["before"].append(before)
        rec["after"].append(policy.law.theta_hat.copy())
        rec["ls"].append(sup.theta_ls.copy())
        rec["sigma"].append(sup.sigma_ls.copy())
        rec["bound"].append(sup.reset_bound.copy())
        tau = policy.act()
        rec["obs"].append(obs)
        rec["tau"].append(tau)
        rec["count"].append(policy.diagnostics()["switch_count"])
        obs, _, terminated, _, _ = env.step(tau)
        assert not terminated.any()
    env.close()
    out = {k: np.array(v) for k, v in rec.items()}
    out["theta"] = theta
    return out


@pytest.mark.parametrize("ofb", [False, True])
def test_robust_equals_the_numpy_reference(ofb):
    """6 s on two randomized plants: torques, θ̂, σ and every switch as the NumPy law."""
    name = "mm_robust_ofb" if ofb else "mm_robust"
    run = closed_loop(name, [40001, 40002], 1200)
    ref = RobustReference(ofb, 2, DEFAULT_CONFIDENCE_OFB if ofb else DEFAULT_CONFIDENCE)
    ref.reset(run["obs"][0])
    for k in range(len(run["obs"])):
        tau, diag = ref.step(run["obs"][k])
        np.testing.assert_allclose(run["tau"][k], tau, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(run["after"][k], diag["theta_hat"], rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(run["count"][k], diag["switch_count"])
        # σ_j: ξ⁻¹'s diagonal from a dense inverse against a Cholesky factor agrees to about
        # cond(ξ_s)·u ≤ 1.5e-8 relative (the well-posed gate); the residual is a difference.
        np.testing.assert_allclose(run["sigma"][k], ref.sigma, rtol=1e-6, equal_nan=True)
    # The episodes exercise the resets: every env resets, and more than once in all.
    resets = (run["after"] != run["before"]).any(axis=2).sum(axis=0)
    assert run["count"][-1].min() >= 1 and resets.min() >= 1 and resets.sum() >= 10


def test_resets_move_theta_hat_closer_to_the_plant_where_the_bound_holds():
    """The defining property, on 8 randomized plants (tuning seeds), 6 s each: a coordinate is
    reset only where U_j(v) = ΔW_j^LS(v) + κσ_j|v − θ̂_j|/γ_j < 0, only to a grid value and only
    with θ_LS available; wherever |θ_LS,j − θ_j| ≤ κσ_j, it then moves θ̂_j closer to θ_j (by
    the algebra ΔW_j(v) ≤ U_j(v)); with κ large, resets never happen and the law is CAC."""
    run = closed_loop("mm_robust", list(range(40010, 40018)), 1200)
    kappa = DEFAULT_CONFIDENCE
    gamma = np.diag(presets.GAMMA_STATE_FEEDBACK)
    grid = presets.paper_grid().values
    h, v, t, sig = run["before"], run["after"], run["ls"], run["sigma"]
    moved = h != v
    assert not moved[np.isnan(sig)].any()
    k, e, j = np.nonzero(moved)
    for kk, ee, jj in zip(k, e, j, strict=True):
        assert np.any(grid[jj] == v[kk, ee, jj])
    u = (0.5 * ((v - t) ** 2 - (h - t) ** 2) + kappa * sig * np.abs(v - h)) / gamma
    assert np.all(u[moved] < 1e-15)  # < 0 in the kernel; this sum rounds differently
    # reset_bound: Σ_j U_j over the parameters reset at the step, ≤ 0 (0 without a reset)
    np.testing.assert_allclose(run["bound"], np.where(moved, u, 0.0).sum(axis=2), atol=1e-15)
    assert np.all(run["bound"] <= 0.0) and np.all(run["bound"][~moved.any(axis=2)] == 0.0)
    theta = run["theta"][None]
    holds = moved & (np.abs(t - theta) <= kappa * sig)
    assert np.all(np.abs(v - theta)[holds] < np.abs(h - theta)[holds])
    assert holds.sum() >= 20 and moved[:, :, 6].sum() > 0  # gravity θ7 among them
    # Not every coordinate is reset together: the rule is per parameter.
    assert np.any(moved.any(axis=2) & ~moved.all(axis=2))
    # A κ no bound can meet: no reset ever, the torques are CAC's bit for bit.
    huge = closed_loop("mm_robust", [40010, 40011], 400, confidence=1e12)
    cac = make_policy("cac")
    for k in range(400):
        np.testing.assert_array_equal(
            huge["tau"][k], cac.predict(huge["obs"][k], episode_start=k == 0)[0]
        )
    assert huge["count"][-1].sum() == 0


def test_batch_on_all_cores_equals_envs_one_at_a_time():
    """n = 264 envs (the parallel pass) against 4 of them stepped one env per policy, with an
    episode start in one env midway: torques, diagnostics, σ and switch times bit for bit."""
    n = PARALLEL_MIN_BATCH + 8
    assert n >= PARALLEL_MIN_BATCH
    obs = observation_sequences(n, 300, seed=12)
    rows = [0, 17, n // 2, n - 1]
    big = make_policy("mm_robust")
    singles = [make_policy("mm_robust") for _ in rows]
    for k in range(obs.shape[0]):
        start = np.zeros(n, dtype=bool)
        start[17] = k == 150
        a_big, _ = big.predict(obs[k], episode_start=start)
        for r, single in zip(rows, singles, strict=True):
            a, _ = single.predict(obs[k, r], episode_start=bool(start[r]))
            np.testing.assert_array_equal(a_big[r], a)
            np.testing.assert_array_equal(big.supervisor.sigma_ls[r], single.supervisor.sigma_ls[0])
    d_big = big.diagnostics()
    for r, single in zip(rows, singles, strict=True):
        for key, value in single.diagnostics().items():
            np.testing.assert_array_equal(d_big[key][r], value[0], err_msg=key)
        assert big.switch_times(r) == single.switch_times(0)
    assert d_big["switch_count"][rows].sum() > 0


@pytest.mark.parametrize(
    "overrides, key",
    [
        ({"confidence": -0.5}, "confidence"),
        ({"confidence": float("nan")}, "confidence"),
        ({"confidence": float("inf")}, "confidence"),
        ({"confidence": "high"}, "confidence"),
        ({"confidence": [1.0, 2.0]}, "confidence"),
        ({"confidence": True}, "confidence"),
        ({"candidates": np.zeros((3, 8))}, "candidates"),
        ({"gamma": np.eye(8) + 0.1 * np.eye(8, k=1) + 0.1 * np.eye(8, k=-1)}, "gamma"),
    ],
)
@pytest.mark.parametrize("name", ["mm_robust", "mm_robust_ofb"])
def test_bad_overrides_raise_naming_the_key(name, overrides, key):
    with pytest.raises(ValueError, match=key):
        make_policy(name, **overrides)


def test_confidence_is_only_for_the_robust_law_and_recorded():
    with pytest.raises(ValueError, match="confidence"):
        make_policy("mm_instant", confidence=1.0)
    assert make_policy("mm_robust").config["confidence"] == DEFAULT_CONFIDENCE
    assert make_policy("mm_robust_ofb").config["confidence"] == DEFAULT_CONFIDENCE_OFB
    assert make_policy("mm_robust", confidence=0.5).supervisor.confidence == 0.5
    with pytest.raises(RuntimeError, match="own decisions"):
        make_policy("mm_robust").supervisor.request_reset(np.array([0]), np.array([0]))


def test_the_sigma_lane_module_is_what_its_generator_writes():
    """The generated σ code (``_robust_lanes.py``) equals its generator's output to the byte:
    a hand edit, or a change of the generator or the layout without regenerating, shows here."""
    on_disk = _generate_robust_lanes.TARGET.read_text(encoding="utf-8")
    assert on_disk == _generate_robust_lanes.module_source()
