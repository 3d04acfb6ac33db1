"""Scenarios: named, documented configurations of env options and policy overrides.

A scenario is data — env id and constructor arguments, reset options, duration, seeds, and the
runs (a label, a policy name with overrides, and run-specific env options). Every run of a
scenario plays the same seeds, so run k and run j face the same plants.

:func:`parse_policies` reads the ``NAME`` / ``KIND:PATH`` policy syntax of both ``--policy``
and a study file's runs.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from phantom_mmac._io import jsonable
from phantom_mmac._runtime import CliError
from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.evaluate import conditions
from phantom_mmac.policies import presets
from phantom_mmac.policies.registry import POLICY_NAMES

REFERENCE_PERIOD = 8.0  # s, the paper's square wave
HELD_OUT_SEED_BASE = 10_000
# Scenario seed ranges start 10000 apart (paper 0, held-out 10000, conditions 20000): with at
# most this many, a scenario never plays the seeds of the next block.
MAX_SEEDS = 10_000
#: the policies given by a model path (``KIND:PATH``): learned agents
LEARNED_KINDS = ("residual", "switching", "zoo")
# where the shipped agents join a default run: the paper's experiment and the held-out plants
LEARNED_SCENARIOS = ("paper_state_feedback", "randomized")


def canonical(value: Any) -> Any:
    """``value`` with every list and tuple as a tuple and every mapping as a dict, recursively
    (anything else as given): the one form of a scenario's options, so that a scenario read
    from a study file (lists) equals the one written here (tuples)."""
    if isinstance(value, Mapping):
        return {k: canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return tuple(canonical(v) for v in value)
    return value


@dataclasses.dataclass(frozen=True)
class PolicyRun:
    """One run of a scenario: the policy it plays (a fixed controller by name with its
    ``overrides``, or a learned agent from ``model_path``), under ``label``, with its
    ``env_options``."""

    label: str
    policy: str
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    env_options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    model_path: str | None = None  # learned policies: the saved model the user named
    # a policy from anywhere (evaluate.policy_sources): a zero-argument callable that builds
    # the run's policy instead of ``policy`` / ``model_path`` (``policy`` then says what it is);
    # a failure of that policy ends the run's episodes, not the evaluation (runner.play)
    factory: Callable[[], Any] | None = None

    def __post_init__(self) -> None:
        for name in ("overrides", "env_options"):
            object.__setattr__(self, name, canonical(getattr(self, name)))

    def describe(self) -> dict[str, Any]:
        """The run as JSON-ready data (summary.json's ``runs``): label, policy, overrides, env
        options, model path."""
        return {
            "label": self.label,
            "policy": self.policy,
            "overrides": jsonable(self.overrides),
            "env_options": jsonable(self.env_options),
            "model_path": self.model_path,
        }


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    runs: tuple[PolicyRun, ...]
    env_id: str = "PhantomTracking-v1"
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    reset_options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    duration: float = 24.0
    n_seeds: int = 1
    period: float | None = REFERENCE_PERIOD
    keep_traces: int = 1  # episodes per run whose full traces are saved
    seed_base: int = 0  # episode seeds are seed_base, seed_base + 1, ...
    event_time: float | None = None  # s: a sudden plant change (the *_after_event metrics)

    def __post_init__(self) -> None:
        object.__setattr__(self, "runs", tuple(self.runs))
        for name in ("env_kwargs", "reset_options"):
            object.__setattr__(self, name, canonical(getattr(self, name)))

    def seeds(self, n_seeds: int | None = None) -> list[int]:
        """The episode seeds: ``seed_base``, ``seed_base + 1``, … — ``n_seeds`` of them, or the
        scenario's own number."""
        return [self.seed_base + i for i in range(n_seeds or self.n_seeds)]

    def with_runs(self, runs: tuple[PolicyRun, ...]) -> Scenario:
        """This scenario with ``runs`` instead of its own (plants, seeds and length kept)."""
        return dataclasses.replace(self, runs=runs)

    def describe(self) -> dict[str, Any]:
        """The scenario as JSON-ready data (config.json's ``scenarios``): env, options, length,
        seeds and every run's :meth:`PolicyRun.describe`."""
        return {
            "name": self.name,
            "description": self.description,
            "env_id": self.env_id,
            "env_kwargs": jsonable(self.env_kwargs),
            "reset_options": jsonable(self.reset_options),
            "duration": self.duration,
            "period": self.period,
            "event_time": self.event_time,
            "runs": [r.describe() for r in self.runs],
        }


_NOMINAL = tuple(float(v) for v in NOMINAL_THETA)
_GAMMA_SF = float(presets.GAMMA_STATE_FEEDBACK[0, 0])


def default_run(name: str) -> PolicyRun:
    """The run of a fixed policy by name with the scenario-independent defaults."""
    return PolicyRun(name, name, {"theta": _NOMINAL} if name == "computed_torque" else {})


def parse_policies(specs: Sequence[str]) -> list[PolicyRun]:
    """The runs of ``--policy`` specs (``NAME`` or ``KIND:PATH``, the syntax of a study's
    ``policy`` key too); CliError ("--policy SPEC: ...") for an unknown policy or an
    unreadable model path. A learned agent's files are checked later (evaluate's
    ``check_agent``)."""
    runs = []
    for spec in specs:
        name, _, path = spec.partition(":")
        if path:
            if name not in LEARNED_KINDS:
                raise CliError(f"--policy {spec}: a model path goes with {LEARNED_KINDS}")
            model = Path(path)
            is_zoo = name == "zoo"  # an rl-zoo3 run folder (train/zoo_agent.py), not a file
            if not (model.is_dir() if is_zoo else model.is_file()) or not os.access(model, os.R_OK):
                kind = "folder" if is_zoo else "file"
                raise CliError(f"--policy {spec}: cannot read model {kind} {path}")
            from phantom_mmac.train.agents import agent_label

            runs.append(PolicyRun(agent_label(name, model), name, model_path=str(model)))
        elif name in POLICY_NAMES:
            runs.append(default_run(name))
        elif name in LEARNED_KINDS:
            raise CliError(f"--policy {name} needs a model path: {name}:PATH")
        else:
            raise CliError(
                f"--policy {spec}: unknown policy; accepted: {', '.join(POLICY_NAMES)}, "
                f"or {'/'.join(LEARNED_KINDS)}:PATH"
            )
    return runs


# +50 g: with +100 g, joint 2's gravity torque (≈0.30 N·m) would sit at its 0.32 N·m limit
PAYLOAD_STEP_KG = 0.05
PAYLOAD_STEP_TIME = 12.0
# ×3 the nominal friction (Coulomb 0.01 → 0.03 N m): beyond the randomized range (×0.5–2), yet
# below a tenth of the torque limits; at the same time as the payload step, on a reference edge
FRICTION_STEP_FACTOR = 3.0
FRICTION_STEP_TIME = PAYLOAD_STEP_TIME

PAPER_STATE_FEEDBACK = Scenario(
    name="paper_state_feedback",
    description=(
        "Figs. 2-4: filtered square wave on all joints, nominal plant, theta_hat(0) = 0, paper "
        "gains, backward-difference velocity; CAC against Theorem 2 (mm_instant), with PD and "
        "computed torque (true nominal theta) as lower and upper references, and Algorithm 1."
    ),
    runs=(
        PolicyRun("pd", "pd"),
        PolicyRun("computed_torque", "computed_torque", {"theta": _NOMINAL}),
        PolicyRun("cac", "cac"),
        PolicyRun("mm_instant", "mm_instant"),
        PolicyRun("mm_instant gate=identified", "mm_instant", {"gate": "identified"}),
        PolicyRun("mm_prerouted", "mm_prerouted"),
        PolicyRun("mm_robust", "mm_robust"),  # beyond the paper (docs/controllers.md)
    ),
)

PAPER_OUTPUT_FEEDBACK = Scenario(
    name="paper_output_feedback",
    description=(
        "Figs. 5-7: the same experiment with the high-gain observer (H1 = 15, H2 = 5, "
        "eps = 0.05) and Gamma = I in mN m units; CAOFB against Theorem 3 (mm_instant_ofb)."
    ),
    runs=(
        PolicyRun("cac_ofb", "cac_ofb"),
        PolicyRun("mm_instant_ofb", "mm_instant_ofb"),
        PolicyRun("mm_prerouted_ofb", "mm_prerouted_ofb"),
        PolicyRun("mm_robust_ofb", "mm_robust_ofb"),  # beyond the paper (docs/controllers.md)
    ),
)

EPSILONS = (0.03, 0.035, 0.04, 0.045, 0.05, 0.06)
OBSERVER_EPSILON = Scenario(
    name="observer_epsilon",
    description=(
        "CAOFB with eps from 0.03 to 0.06 (the paper: 0.05 works, 0.04 goes unbounded on the "
        "robot), with both observer discretisations, without and with a one-sample actuation "
        "delay."
    ),
    runs=tuple(
        PolicyRun(
            f"cac_ofb eps={eps:g} {disc} delay={delay}",
            "cac_ofb",
            # the study includes Euler's unstable ε (< 0.03665 s, see HighGainObserver)
            {"epsilon": eps, "discretization": disc, "allow_unstable": True},
            {"delay": delay},
        )
        for disc in ("euler", "exact")
        for delay in (0, 1)
        for eps in EPSILONS
    ),
)

PAYLOAD_STEP = Scenario(
    name="payload_step",
    description=(
        f"A sudden tip payload of +{PAYLOAD_STEP_KG * 1000:.0f} g at t = {PAYLOAD_STEP_TIME:g} s "
        "(chosen so that joint 2 keeps torque headroom), all adaptive policies."
    ),
    reset_options={"payload_schedule": [(PAYLOAD_STEP_TIME, PAYLOAD_STEP_KG)]},
    event_time=PAYLOAD_STEP_TIME,
    runs=(
        PolicyRun("cac", "cac"),
        PolicyRun("mm_instant", "mm_instant"),
        PolicyRun("mm_instant gate=identified", "mm_instant", {"gate": "identified"}),
        # claim 9 with a regression that forgets pre-change data (a departure from the paper)
        PolicyRun("mm_instant forgetting=1/s", "mm_instant", {"forgetting": 1.0}),
        PolicyRun("mm_prerouted", "mm_prerouted"),
        PolicyRun("cac_ofb", "cac_ofb"),
        PolicyRun("mm_instant_ofb", "mm_instant_ofb"),
    ),
)

FRICTION_STEP = Scenario(
    name="friction_step",
    description=(
        f"A sudden friction change: viscous and Coulomb friction x{FRICTION_STEP_FACTOR:g} at "
        f"t = {FRICTION_STEP_TIME:g} s (friction is outside the controllers' 8-parameter model), "
        "nominal plant, the adaptive policies of payload_step."
    ),
    reset_options={"friction_schedule": [(FRICTION_STEP_TIME, FRICTION_STEP_FACTOR)]},
    event_time=FRICTION_STEP_TIME,
    runs=(
        PolicyRun("cac", "cac"),
        PolicyRun("mm_instant", "mm_instant"),
        PolicyRun("mm_prerouted", "mm_prerouted"),
        PolicyRun("cac_ofb", "cac_ofb"),
        PolicyRun("mm_instant_ofb", "mm_instant_ofb"),
    ),
)

GAIN_REDUCTION = Scenario(
    name="gain_reduction",
    description=(
        "The claim that switching needs smaller gains: CAC at the paper's Gamma against "
        "mm_instant at Gamma/10 and Gamma/100, and both with K_P, K_D halved."
    ),
    runs=(
        PolicyRun("cac Gamma", "cac"),
        PolicyRun("cac Gamma/10", "cac", {"gamma": _GAMMA_SF / 10}),
        PolicyRun("mm_instant Gamma/10", "mm_instant", {"gamma": _GAMMA_SF / 10}),
        PolicyRun("mm_instant Gamma/100", "mm_instant", {"gamma": _GAMMA_SF / 100}),
        PolicyRun(
            "cac Kp,Kd/2",
            "cac",
            {"kp": (np.diag(presets.KP) / 2).tolist(), "kd": (np.diag(presets.KD) / 2).tolist()},
        ),
        PolicyRun(
            "mm_instant Kp,Kd/2 Gamma/10",
            "mm_instant",
            {
                "gamma": _GAMMA_SF / 10,
                "kp": (np.diag(presets.KP) / 2).tolist(),
                "kd": (np.diag(presets.KD) / 2).tolist(),
            },
        ),
    ),
)


RANDOMIZED = Scenario(
    name="randomized",
    description=(
        "Monte Carlo over plants drawn as PhantomTrackingRandomized-v1 draws them (masses and "
        "inertias +-20 %, tip mass 35-65 g, payload 0-50 g, friction x0.5-2, and with "
        "probability 1/2 a payload step); the same seeds for every policy."
    ),
    env_id="PhantomTrackingRandomized-v1",
    n_seeds=50,
    # held out from training: `train` seeds its envs 0..n_envs-1 and evaluates on 1e6+, 2e6+
    seed_base=HELD_OUT_SEED_BASE,
    keep_traces=0,
    # claim 1 under both gates here too
    runs=tuple(default_run(name) for name in POLICY_NAMES)
    + (PolicyRun("mm_instant gate=identified", "mm_instant", {"gate": "identified"}),),
)



def _conditions_runs(cells: tuple[conditions.Cell, ...]) -> tuple[PolicyRun, ...]:
    return tuple(PolicyRun(**spec) for spec in conditions.run_specs(cells))


_CONDITIONS_TEXT = (
    "Theorem 2 against CAC and Theorem 3 against CAOFB (paired, same settings on both sides) "
    "over the choices the paper leaves open, one at a time around the paper's setting plus "
    "the slices gate x Gamma and forgetting x payload step (docs/conditions_map.md)"
)
CONDITIONS_MAP_NOMINAL = Scenario(
    name="conditions_map_nominal",
    description=f"{_CONDITIONS_TEXT}; the nominal plant.",
    runs=_conditions_runs(conditions.MAP_CELLS),
    keep_traces=0,
    event_time=conditions.STEP_TIME,
)
CONDITIONS_MAP_RANDOMIZED = Scenario(
    name="conditions_map_randomized",
    description=(
        f"{_CONDITIONS_TEXT}; {conditions.RANDOMIZED_PLANTS} plants drawn as "
        "PhantomTrackingRandomized-v1 draws them, without its random payload step (the map's "
        "payload step is a choice of its own), seeds of their own."
    ),
    env_id="PhantomTrackingRandomized-v1",
    reset_options={"payload_schedule": []},
    n_seeds=conditions.RANDOMIZED_PLANTS,
    seed_base=conditions.RANDOMIZED_SEED_BASE,
    keep_traces=0,
    event_time=conditions.STEP_TIME,
    runs=_conditions_runs(conditions.MAP_CELLS),
)
CONDITIONS_SLICE = Scenario(
    name="conditions_slice",
    description=(
        "The part of the conditions map in the default run, on the nominal plant: "
        f"{'; '.join(c.label for c in conditions.SLICE_CELLS)}. The full map: --scenario "
        "conditions_map."
    ),
    runs=_conditions_runs(conditions.SLICE_CELLS),
    keep_traces=0,
    event_time=conditions.STEP_TIME,
)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        PAPER_STATE_FEEDBACK,
        PAPER_OUTPUT_FEEDBACK,
        OBSERVER_EPSILON,
        PAYLOAD_STEP,
        FRICTION_STEP,
        GAIN_REDUCTION,
        RANDOMIZED,
        CONDITIONS_SLICE,
        CONDITIONS_MAP_NOMINAL,
        CONDITIONS_MAP_RANDOMIZED,
    )
}
# Names that stand for several scenarios on the command line.
SCENARIO_GROUPS: dict[str, tuple[str, ...]] = {
    "conditions_map": (CONDITIONS_MAP_NOMINAL.name, CONDITIONS_MAP_RANDOMIZED.name),
}
# Scenarios only run when named: the full conditions map (minutes, not the default's seconds).
OPT_IN_SCENARIOS: tuple[str, ...] = SCENARIO_GROUPS["conditions_map"]
DEFAULT_SCENARIOS: tuple[str, ...] = tuple(n for n in SCENARIOS if n not in OPT_IN_SCENARIOS)
