"""examples/custom_controller: the Slotine–Li plug-in, imported as ``module:callable`` from the
example's folder (as PYTHONPATH would put it there, nothing installed), uses only public
imports, registers its entry point, keeps the policy contract, steps as its law says, plays
through ``phantom-mmac evaluate --policy``, and tracks better than PD within the torque limits
while its gravity estimates approach the plant's."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import phantom_mmac.cli as top_cli
from phantom_mmac.envs.dynamics import NOMINAL_THETA, coriolis_matrix, gravity, mass_matrix
from phantom_mmac.envs.observation import make_observation
from phantom_mmac.evaluate import check_policy
from phantom_mmac.evaluate import policy_sources as ps
from phantom_mmac.evaluate.track import TRACK_SCENARIOS
from phantom_mmac.policies import TAU_LIMITS

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "custom_controller"
SPEC = "slotine_li:SlotineLi"


@pytest.fixture(scope="module")
def slotine_li():
    """The example's module, imported from its folder."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(EXAMPLE))
        import slotine_li

        yield slotine_li


def test_only_public_imports_and_the_entry_point_names_the_factory(slotine_li):
    source = (EXAMPLE / "slotine_li.py").read_text()
    imported = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module:
            imported += [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            imported += [a.name for a in node.names]
    ours = [name for name in imported if name.startswith("phantom_mmac")]
    assert ours and not [n for n in ours if any(p.startswith("_") for p in n.split("."))]
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())
    assert project["project"]["entry-points"][ps.ENTRY_POINT_GROUP] == {"slotine_li": SPEC}
    assert project["tool"]["setuptools"]["py-modules"] == ["slotine_li"]
    source = ps.resolve(SPEC)
    assert source.kind == ps.IMPORTED and isinstance(source(), slotine_li.SlotineLi)


def test_it_keeps_the_contract(slotine_li):
    check_policy(slotine_li.SlotineLi)  # raises PolicyContractError naming a broken rule
    check_policy(slotine_li.SlotineLi(gamma=2.0), n_envs=2, steps=30)  # an object: deep copies


def test_a_step_is_the_law(slotine_li):
    """τ = M(q; θ̂) q̈_r + C(q, q̇; θ̂) q̇_r + G(q; θ̂) − K_D s and θ̂' = −Γ Yᵀ s, component j of
    Yᵀ s being sᵀ (M q̈_r + C q̇_r + G) at θ = e_j: computed from M, C and G, not from the
    regressor the controller calls."""
    rng = np.random.default_rng(3)
    n, dt = 4, 0.005
    theta0 = 0.5 * NOMINAL_THETA
    policy = slotine_li.SlotineLi(theta0=theta0, dt=dt)
    q0 = rng.uniform(-0.3, 0.3, (n, 3)) + [0.0, 0.0, 0.5]
    reference = [rng.uniform(-0.5, 0.5, (n, 3)) for _ in range(3)]  # q_d, q̇_d, q̈_d
    reference[0] += q0
    policy.predict(make_observation(q0, *reference), episode_start=np.ones(n, bool))
    theta1 = policy.theta_hat.copy()
    assert np.all(np.abs(theta1) < policy.theta_bound)  # inside the box: no clipping yet
    q1 = q0 + rng.uniform(-1e-3, 1e-3, (n, 3))
    q_d, dq_d, ddq_d = reference
    tau, state = policy.predict(make_observation(q1, *reference), episode_start=np.zeros(n, bool))
    assert state is None and tau.shape == (n, 3)
    dq = (q1 - q0) / dt
    e1, e2 = q1 - q_d, dq - dq_d
    dq_r, ddq_r = dq_d - policy.lam * e1, ddq_d - policy.lam * e2
    s = e2 + policy.lam * e1

    def inverse_dynamics(theta):
        return (
            np.einsum("nij,nj->ni", mass_matrix(q1, theta), ddq_r)
            + np.einsum("nij,nj->ni", coriolis_matrix(q1, dq, theta), dq_r)
            + gravity(q1, theta)
        )

    np.testing.assert_allclose(tau, inverse_dynamics(theta1) - policy.kd * s, rtol=1e-12)
    y_t_s = np.stack([np.sum(s * inverse_dynamics(np.eye(8)[j]), axis=1) for j in range(8)], 1)
    np.testing.assert_allclose(
        policy.theta_hat - theta1, -dt * policy.gamma * y_t_s, rtol=1e-10, atol=1e-18
    )


def test_on_the_nominal_track_it_stays_in_the_limits_and_learns_gravity(slotine_li):
    """One 8 s episode of track_nominal: started about the reference, the commanded torque
    (K_D Λ = the paper's K_P on errors of a few 0.01 rad, plus the feed-forward θ̂ builds up)
    stays within the motors' limits; θ7 and θ8, the gravity loads of joints 2 and 3, are
    excited on every step, so their estimates, from 0, end within 15 % of the plant's."""
    sc = TRACK_SCENARIOS[0]
    env = gym.make(sc.env_id, duration=sc.duration, **dict(sc.env_kwargs))
    obs, _ = env.reset(seed=sc.seed_base)
    policy = slotine_li.SlotineLi()
    peak, start, done = np.zeros(3), True, False
    while not done:
        tau, _ = policy.predict(obs, episode_start=np.array([start]))
        peak, start = np.maximum(peak, np.abs(tau)), False
        obs, _, terminated, truncated, _ = env.step(tau)
        done = terminated or truncated
    env.close()
    assert np.all(peak <= TAU_LIMITS), peak
    assert np.all(peak > 0.01)  # it did push every joint
    learned = policy.theta_hat[0, 6:]
    np.testing.assert_allclose(learned, NOMINAL_THETA[6:], rtol=0.15)


def test_evaluate_policy_plays_it_and_it_tracks_better_than_pd(slotine_li, tmp_path, capsys):
    """The paper's nominal experiment, 4 s: PD leaves about θ7/K_P of static gravity error on
    joint 2 (0.07 rad, docs/controllers.md), which the adapted feed-forward removes."""
    argv = ["evaluate", "--scenario", "paper_state_feedback", "--policy", "pd", "--policy",
            f"sl={SPEC}", "--seeds", "2", "--duration", "4", "--workers", "1", "--quiet",
            "--out", str(tmp_path)]  # fmt: skip
    assert top_cli.main(argv) == 0
    assert capsys.readouterr().err == ""  # nothing ended by its policy
    (folder,) = tmp_path.iterdir()
    runs = json.loads((folder / "summary.json").read_text())["scenarios"][
        "paper_state_feedback"
    ]["runs"]
    assert list(runs) == ["pd", "sl"] and runs["sl"]["policy"] == SPEC
    assert runs["sl"]["termination_reasons"] == ["", ""]
    rms = {k: runs[k]["metrics"]["rms_error_norm"]["mean"] for k in runs}
    assert rms["sl"] < 0.5 * rms["pd"], rms
