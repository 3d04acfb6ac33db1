"""The compiled controllers against a plain NumPy formulation of the same equations.

``mm_instant``, ``mm_instant_ofb`` and ``cac`` run in closed loop on ``PhantomTracking-v1`` for a
nominal episode and a randomized one (long enough for the gate and the resets to act many
times: 4 s, 12 s for the identified gate); the observations they saw are then replayed through
:class:`Reference`, written here from the equations alone (docs/controllers.md,
docs/model.md): the regressor from the inertia matrix's coefficient matrices and
Christoffel symbols (not from the package's closed form), the gate from eigenvalues (not from a
Cholesky test), θ_LS from ``np.linalg.solve``, the nearest grid point from ``argmin``. The
torques, θ̂, θ_LS, ΔW and every switch must agree to rounding (measured: torques to 2e-14
relative, θ̂ to 1e-17, θ_LS to 5e-13 of the grid half-widths).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import phantom_mmac  # noqa: F401  (registers the env ids)
from phantom_mmac.policies import TAU_LIMITS, make_policy, presets

DT = 0.005


# --------------------------------------------------------------------------------------------
# The model: M(q) = Σ θ_k M_k(q), C from Christoffel symbols, G(q) = Σ θ_k G_k(q).
# --------------------------------------------------------------------------------------------
def inertia_coefficients(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M_k(q) (n, 8, 3, 3)`` and ``∂M_k/∂q_i (n, 8, 3, 3, 3)`` (last axis i), from
    M11 = θ1 + θ2 cos²q2 + (θ3 + θ5) sin²q3 + 2θ6 cos q2 sin q3, M22 = θ4, M33 = θ5,
    M23 = M32 = θ6 sin(q3 − q2)."""
    n = q.shape[0]
    c2, s2, c3, s3 = np.cos(q[:, 1]), np.sin(q[:, 1]), np.cos(q[:, 2]), np.sin(q[:, 2])
    s32, c32 = np.sin(q[:, 2] - q[:, 1]), np.cos(q[:, 2] - q[:, 1])
    m = np.zeros((n, 8, 3, 3))
    dm = np.zeros((n, 8, 3, 3, 3))
    m[:, 0, 0, 0] = 1.0
    m[:, 1, 0, 0] = c2**2
    dm[:, 1, 0, 0, 1] = -2 * c2 * s2
    m[:, 2, 0, 0] = s3**2
    dm[:, 2, 0, 0, 2] = 2 * s3 * c3
    m[:, 3, 1, 1] = 1.0
    m[:, 4, 0, 0] = s3**2
    dm[:, 4, 0, 0, 2] = 2 * s3 * c3
    m[:, 4, 2, 2] = 1.0
    m[:, 5, 0, 0] = 2 * c2 * s3
    dm[:, 5, 0, 0, 1] = -2 * s2 * s3
    dm[:, 5, 0, 0, 2] = 2 * c2 * c3
    for i, j in ((1, 2), (2, 1)):
        m[:, 5, i, j] = s32
        dm[:, 5, i, j, 1] = -c32
        dm[:, 5, i, j, 2] = c32
    return m, dm


def gravity_coefficients(q: np.ndarray) -> np.ndarray:
    """``G_k(q) (n, 8, 3)``: G = (0, θ7 cos q2, θ8 sin q3)."""
    g = np.zeros((q.shape[0], 8, 3))
    g[:, 6, 1] = np.cos(q[:, 1])
    g[:, 7, 2] = np.sin(q[:, 2])
    return g


def coriolis_coefficients(dm: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``C_k(q, v) (n, 8, 3, 3)``: C_ij = Σ_l ½(∂M_ij/∂q_l + ∂M_il/∂q_j − ∂M_jl/∂q_i) v_l."""
    christoffel = 0.5 * (
        dm + np.einsum("nkilj->nkijl", dm) - np.einsum("nkjli->nkijl", dm)
    )  # [n, k, i, j, l]
    return np.einsum("nkijl,nl->nkij", christoffel, v)


def regressor(q, v, w, a) -> np.ndarray:
    """Y (n, 3, 8) with Y θ = M(q) a + C(q, v) w + G(q)."""
    m, dm = inertia_coefficients(q)
    c = coriolis_coefficients(dm, v)
    cols = np.einsum("nkij,nj->nki", m, a) + np.einsum("nkij,nj->nki", c, w)
    return np.moveaxis(cols + gravity_coefficients(q), 1, 2)


# --------------------------------------------------------------------------------------------
# The controllers, written from docs/controllers.md.
# --------------------------------------------------------------------------------------------
class Reference:
    """cac / mm_instant / mm_instant_ofb with their default settings, for n envs."""

    def __init__(self, name: str, n: int, gate: str = "wellposed") -> None:
        self.ofb = name.endswith("_ofb")
        self.mm = name.startswith("mm_instant")
        self.kp = np.diag(presets.KP)  # the paper's gains are diagonal
        self.kd = np.diag(presets.KD)
        gamma = presets.GAMMA_OUTPUT_FEEDBACK if self.ofb else presets.GAMMA_STATE_FEEDBACK
        self.gamma = np.diag(gamma)
        self.bound = np.array(presets.THETA_BOUND)
        self.dwell = presets.DWELL_OUTPUT_FEEDBACK if self.ofb else presets.DWELL_STATE_FEEDBACK
        self.grid = presets.paper_grid().values
        self.a = 20.0  # filter bandwidth [rad/s]
        # gate="wellposed": cond(ξ_s) < 1/√u, u the float64 round-off; "identified": the
        # identification-accuracy thresholds.
        self.threshold, self.floor = (
            (np.sqrt(np.finfo(float).eps), 0.0) if gate == "wellposed" else (1e-5, 1e-6)
        )
        h1, h2, eps = presets.OBSERVER_H1, presets.OBSERVER_H2, presets.OBSERVER_EPSILON
        self.obs_a = np.array([[-h1 / eps, 1.0], [-h2 / eps**2, 0.0]])
        self.obs_b = np.array([h1 / eps, h2 / eps**2])
        self.n = n

    def reset(self, obs: np.ndarray) -> None:
        n = self.n
        self.k = 0
        self.q_prev = None
        self.x = np.stack([obs[:, 0:3] - obs[:, 3:6], np.zeros((n, 3))], axis=-1)  # (ê1, ê2)
        self.theta_hat = np.zeros((n, 8))
        self.tau_prev = np.zeros((n, 3))
        self.p_prev = self.r_prev = self.p_f = self.r_f = np.zeros((n, 3, 8))
        self.tau_f = np.zeros((n, 3))
        self.xi = np.zeros((n, 8, 8))
        self.beta = np.zeros((n, 8))
        self.active = np.full(n, -1)
        self.count = np.zeros(n, dtype=int)
        self.last = np.zeros(n, dtype=int)

    def step(self, obs: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        q_enc, q_des, dq_des, ddq_des = obs[:, 0:3], obs[:, 3:6], obs[:, 6:9], obs[:, 9:12]
        if self.ofb:  # Euler step of the high-gain observer with the measured e1
            e1 = q_enc - q_des
            self.x = self.x + DT * (self.x @ self.obs_a.T + e1[..., None] * self.obs_b)
            q, dq = q_des + self.x[..., 0], dq_des + self.x[..., 1]
        else:
            q = q_enc
            dq = dq_des if self.q_prev is None else (q_enc - self.q_prev) / DT
            self.q_prev = q_enc
        e1, e2 = q - q_des, dq - dq_des
        lam = 2.0 / (1.0 + np.linalg.norm(e1, axis=1, keepdims=True))
        s, dq_r = e2 + lam * e1, dq_des - lam * e1
        y = regressor(q, dq_r, dq_des, ddq_des)
        ls = np.full((self.n, 8), np.nan)
        dw = np.full(self.n, np.nan)
        if self.mm:
            ls, dw = self.supervise(q, dq)
        tau = np.einsum("nij,nj->ni", y, self.theta_hat) - e1 * self.kp - e2 * self.kd
        used = self.theta_hat.copy()
        self.theta_hat = np.clip(
            self.theta_hat - DT * self.gamma * np.einsum("nji,nj->ni", y, s),
            -self.bound,
            self.bound,
        )
        self.tau_prev = np.clip(tau, -TAU_LIMITS, TAU_LIMITS)
        self.k += 1
        diag = {"theta_hat": used, "theta_ls": ls, "delta_w": dw, "dq_hat": dq}
        diag.update(active_candidate=self.active.copy(), switch_count=self.count.copy())
        return tau, diag

    def supervise(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Algorithm 2 with the filtered momentum model; resets self.theta_hat in place."""
        zero = np.zeros_like(q)
        m, dm = inertia_coefficients(q)
        p_now = np.einsum("nkij,nj->nik", m, dq)  # Y_p θ = M(q) q̇
        kinetic = np.einsum("nkji,nj->nik", coriolis_coefficients(dm, dq), dq)  # C(q, q̇)ᵀ q̇
        r_now = regressor(q, zero, zero, zero) - kinetic  # Y_G − Y_k
        keep = np.exp(-self.a * DT)
        if self.k > 0:  # trapezoidal regressors, exact zero-order hold for the torque
            self.p_f = keep * self.p_f + 0.5 * (1 - keep) * (p_now + self.p_prev)
            self.r_f = keep * self.r_f + 0.5 * (1 - keep) * (r_now + self.r_prev)
            self.tau_f = keep * self.tau_f + (1 - keep) * self.tau_prev
            y_data = self.a * (p_now - self.p_f) + self.r_f
            self.xi = self.xi + DT * np.einsum("nji,njk->nik", y_data, y_data)
            self.beta = self.beta + DT * np.einsum("nji,nj->ni", y_data, self.tau_f)
        self.p_prev, self.r_prev = p_now, r_now
        ls = np.full((self.n, 8), np.nan)
        dw = np.full(self.n, np.nan)
        for i in range(self.n):
            xi_s = self.xi[i] * np.outer(self.bound, self.bound)
            trace = np.trace(xi_s)
            gate = max(self.threshold * trace, self.floor)
            if not (trace > 0 and np.linalg.eigvalsh(xi_s)[0] > gate):
                continue
            ls[i] = np.linalg.solve(self.xi[i], self.beta[i])
            nearest = [np.argmin(np.abs(v - t)) for v, t in zip(self.grid, ls[i], strict=True)]
            cand = np.array([v[j] for v, j in zip(self.grid, nearest, strict=True)])
            w_cand = 0.5 * np.sum((cand - ls[i]) ** 2 / self.gamma)
            dw[i] = w_cand - 0.5 * np.sum((self.theta_hat[i] - ls[i]) ** 2 / self.gamma)
            if dw[i] < 0 and (self.k - self.last[i]) * DT >= self.dwell * (1 - 1e-12):
                index = int(np.ravel_multi_index(nearest, [len(v) for v in self.grid]))
                self.count[i] += index != self.active[i]
                self.active[i] = index
                self.last[i] = self.k
                self.theta_hat[i] = cand
        return ls, dw


def play(name: str, randomize: bool, steps: int, **overrides) -> dict[str, np.ndarray]:
    """``steps`` steps of an episode of the package's policy: observations, torques,
    diagnostics."""
    env = gym.make("PhantomTracking-v1", randomize=randomize)
    obs, _ = env.reset(seed=11)
    policy = make_policy(name, **overrides)
    record: dict[str, list] = {"obs": [], "tau": []}
    for k in range(steps):
        tau, _ = policy.predict(obs, episode_start=k == 0)
        record["obs"].append(obs)
        record["tau"].append(tau)
        for key, value in policy.diagnostics().items():
            record.setdefault(key, []).append(value[0])
        obs, _, terminated, truncated, _ = env.step(tau)
        assert not terminated
    env.close()
    return {key: np.array(value) for key, value in record.items()}


# seconds: the well-posed gate admits θ_LS from 0.3 s and resets dozens of times by 2 s; the
# identified one waits for θ_LS until about 4.3 s and resets 2 + 47 times by 12 s
@pytest.mark.parametrize(
    "name, gate, seconds",
    [
        ("mm_instant", "wellposed", 4.0),
        ("mm_instant_ofb", "wellposed", 4.0),
        ("mm_instant", "identified", 12.0),
        ("cac", None, 4.0),
    ],
)
def test_policy_equals_the_numpy_reference(name, gate, seconds):
    overrides = {"gate": gate} if gate else {}
    steps = round(seconds / DT)
    runs = [play(name, randomize, steps, **overrides) for randomize in (False, True)]
    obs = np.stack([r["obs"] for r in runs], axis=1)  # (steps, 2, 12): both episodes at once
    ref = Reference(name, 2, gate or "wellposed")
    ref.reset(obs[0])
    switches = 0
    for k in range(steps):
        tau, diag = ref.step(obs[k])
        for i, run in enumerate(runs):
            np.testing.assert_allclose(run["tau"][k], tau[i], rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(run["dq_hat"][k], diag["dq_hat"][i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(
                run["theta_hat"][k], diag["theta_hat"][i], rtol=1e-12, atol=1e-15
            )
            for key in ("active_candidate", "switch_count"):
                assert run[key][k] == diag[key][i], (name, i, k, key)
            if name == "cac":
                assert np.isnan(run["theta_ls"][k]).all() and np.isnan(run["delta_w"][k])
                continue
            assert np.isnan(run["theta_ls"][k, 0]) == np.isnan(diag["theta_ls"][i, 0]), (i, k)
            if np.isfinite(diag["theta_ls"][i, 0]):
                scale = np.array(presets.THETA_BOUND)
                # Two solves of one ξ agree to about cond(ξ_s)·u: the well-posed gate admits
                # cond < 1/√u ≈ 6.7e7, so up to 1.5e-8 relative (1e-10 once well excited).
                # (norm-wise: the bound is on the vector, not on each entry)
                got, want = run["theta_ls"][k] / scale, diag["theta_ls"][i] / scale
                assert np.abs(got - want).max() <= 1e-7 * max(1.0, np.abs(want).max()), (i, k)
                # ΔW is a difference of two larger terms: agreement to rounding of them
                np.testing.assert_allclose(
                    run["delta_w"][k], diag["delta_w"][i], rtol=1e-7, atol=1e-12
                )
    for run in runs:
        switches += run["switch_count"][-1]
    if name == "cac":
        assert switches == 0
    else:  # the episodes exercise the resets (85, 100 and 49 of them, in the order above)
        assert switches >= 20
