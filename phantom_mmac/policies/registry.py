"""The fixed controllers by name: ``make_policy(name, dt=0.005, **overrides) -> Policy``.

| name | velocity source | law | supervisor |
|---|---|---|---|
| ``pd`` | backward difference | PD | — |
| ``computed_torque`` | backward difference | computed torque, given ``theta=`` | — |
| ``cac`` | backward difference | CAC, Γ = GAMMA_STATE_FEEDBACK | — |
| ``cac_ofb`` | high-gain observer | CAC, Γ = GAMMA_OUTPUT_FEEDBACK | — |
| ``mm_prerouted`` | backward difference | CAC + candidates (4) | Alg. 1, t_d = 3 ms |
| ``mm_prerouted_ofb`` | high-gain observer | CAC + candidates (5) | Alg. 1, t_d = 5 ms |
| ``mm_instant`` | backward difference | CAC | Alg. 2, t_d = 3 ms (Thm 2) |
| ``mm_instant_ofb`` | high-gain observer | CAC | Alg. 2, t_d = 5 ms (Thm 3) |
| ``mm_robust`` | backward difference | CAC | robust per-parameter resets (beyond the paper) |
| ``mm_robust_ofb`` | high-gain observer | CAC | the same, t_d = 5 ms (beyond the paper) |

Every controller is built from the nominal model and its gains (presets.py), never from the
plant's θ; only ``computed_torque`` is handed θ, as the ideal reference. Overrides are checked:
an unknown key, or an invalid value, raises ``ValueError`` naming it. See docs/controllers.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from phantom_mmac._validate import integer, real_array, real_scalar
from phantom_mmac.envs.dynamics import validate_theta
from phantom_mmac.policies import presets
from phantom_mmac.policies.adaptive import CACLaw
from phantom_mmac.policies.base import ControllerPolicy, Policy
from phantom_mmac.policies.baselines import CT_KD, CT_KP, ComputedTorqueLaw, PDLaw
from phantom_mmac.policies.candidates import (
    BRUTE_FORCE_LIMIT,
    CandidateGrid,
    CandidateList,
    CandidateSet,
)
from phantom_mmac.policies.observer import (
    DISCRETIZATIONS,
    BackwardDifference,
    HighGainObserver,
    VelocitySource,
)
from phantom_mmac.policies.robust import (
    DEFAULT_CONFIDENCE,
    DEFAULT_CONFIDENCE_OFB,
    RobustSupervisor,
)
from phantom_mmac.policies.switching import (
    DEFAULT_EXCITATION_FLOOR,
    DEFAULT_EXCITATION_THRESHOLD,
    DEFAULT_FILTER_BANDWIDTH,
    DEFAULT_GATE,
    DEFAULT_PREDICTION_MODEL,
    GATES,
    PREDICTION_MODELS,
    InstantaneousSupervisor,
    PreroutedSupervisor,
    make_prediction_model,
)

POLICY_NAMES: tuple[str, ...] = (
    "pd",
    "computed_torque",
    "cac",
    "cac_ofb",
    "mm_prerouted",
    "mm_prerouted_ofb",
    "mm_instant",
    "mm_instant_ofb",
    "mm_robust",
    "mm_robust_ofb",
)
#: one line per name, for listings (the table of the module docstring in words)
POLICY_DESCRIPTIONS: dict[str, str] = {
    "pd": "PD on a backward-difference velocity",
    "computed_torque": "computed torque with a given plant theta (the ideal reference)",
    "cac": "certainty-equivalence adaptive control (CAC), backward-difference velocity",
    "cac_ofb": "CAC with the high-gain observer (output feedback, CAOFB)",
    "mm_prerouted": "CAC + 4 candidate models, Algorithm 1 (t_d = 3 ms)",
    "mm_prerouted_ofb": "CAC + 5 candidate models, Algorithm 1, high-gain observer (t_d = 5 ms)",
    "mm_instant": "CAC + instantaneous switching, Algorithm 2 (Theorem 2, t_d = 3 ms)",
    "mm_instant_ofb": "Algorithm 2 with the high-gain observer (Theorem 3, t_d = 5 ms)",
    "mm_robust": "CAC + robust per-parameter resets (beyond the paper)",
    "mm_robust_ofb": "robust per-parameter resets with the high-gain observer (beyond the paper)",
}
VELOCITY_SOURCES = ("backward_difference", "observer")
DEFAULT_DECAY_RATE = 0.0  # Alg. 1 tests V̇ ≤ k_f as the paper's step C states (see docs)

_VELOCITY_KEYS = ("velocity", "epsilon", "h1", "h2", "discretization", "allow_unstable")
_CAC_KEYS = ("kp", "kd", "lambda0", "gamma", "theta0", "theta_bounds", *_VELOCITY_KEYS)
_SUPERVISOR_KEYS = ("dwell", "candidates", "grid_count")
ACCEPTED_OVERRIDES: dict[str, tuple[str, ...]] = {
    "pd": ("kp", "kd", *_VELOCITY_KEYS),
    "computed_torque": ("theta", "kp", "kd", *_VELOCITY_KEYS),
    "cac": _CAC_KEYS,
    "mm_prerouted": (*_CAC_KEYS, *_SUPERVISOR_KEYS, "k_f", "decay_rate"),
    "mm_instant": (
        *_CAC_KEYS,
        *_SUPERVISOR_KEYS,
        "prediction_model",
        "forgetting",
        "gate",
        "excitation_threshold",
        "excitation_floor",
        "filter_bandwidth",
    ),
}
ACCEPTED_OVERRIDES["mm_robust"] = (*ACCEPTED_OVERRIDES["mm_instant"], "confidence")
for _base in ("cac", "mm_prerouted", "mm_instant", "mm_robust"):
    ACCEPTED_OVERRIDES[f"{_base}_ofb"] = ACCEPTED_OVERRIDES[_base]


# --------------------------------------------------------------------------------------------
# Validation of override values.
# --------------------------------------------------------------------------------------------
def _spd_matrix(name: str, value: Any, size: int) -> np.ndarray:
    """A symmetric positive definite ``(size, size)`` matrix from a scalar, its ``(size,)``
    diagonal or the matrix itself."""
    arr = real_array(name, value)
    if arr.shape in ((), (size,)):
        arr = np.diag(np.broadcast_to(arr, (size,)))
    if arr.shape != (size, size):
        raise ValueError(
            f"{name} must be a scalar, a ({size},) diagonal or a ({size}, {size}) matrix, "
            f"got shape {arr.shape}"
        )
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise ValueError(f"{name} must be symmetric")
    eigenvalues = np.linalg.eigvalsh(arr)
    if not np.all(eigenvalues > 0):
        raise ValueError(f"{name} must be positive definite, got eigenvalues {eigenvalues}")
    return arr


def _vector(name: str, value: Any, size: int) -> np.ndarray:
    return real_array(name, value, [(size,)])


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def _candidates(value: Any) -> CandidateSet:
    """A CandidateGrid / CandidateList as given; a ``(K, 8)`` array as the list of its rows;
    otherwise a sequence of 8 value arrays (one per parameter, strictly increasing) as a grid."""
    if isinstance(value, CandidateSet):
        cands = value
    else:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            arr = None  # ragged: one array of values per parameter
        try:
            if arr is not None and arr.ndim == 2 and arr.shape[1] == 8:
                cands = CandidateList(arr)
            elif isinstance(value, list | tuple) and len(value) == 8:
                cands = CandidateGrid(value)
            else:
                raise ValueError(f"got {value!r}")
        except ValueError as err:
            raise ValueError(
                "candidates must be a CandidateGrid, a CandidateList, a (K, 8) array or 8 "
                f"strictly increasing non-empty value arrays: {err}"
            ) from None
    if cands.n_params != 8:
        raise ValueError(f"candidates must have 8 parameters, got {cands.n_params}")
    return cands


# --------------------------------------------------------------------------------------------
# Building.
# --------------------------------------------------------------------------------------------
class _Overrides:
    """The caller's overrides, consumed key by key with defaults; records the resolved values."""

    def __init__(self, name: str, given: dict[str, Any]) -> None:
        accepted = ACCEPTED_OVERRIDES[name]
        unknown = sorted(set(given) - set(accepted))
        if unknown:
            raise ValueError(
                f"unknown override(s) {unknown} for policy {name!r}; accepted: {sorted(accepted)}"
            )
        self.given = given
        self.resolved: dict[str, Any] = {}

    def get(self, key: str, default: Any, check: Callable[[str, Any], Any]) -> Any:
        value = check(key, self.given[key]) if key in self.given else default
        self.resolved[key] = value
        return value


def _velocity_source(o: _Overrides, dt: float, ofb: bool) -> VelocitySource:
    kind = o.get("velocity", "observer" if ofb else "backward_difference", _vel_choice)
    observer_keys = [k for k in _VELOCITY_KEYS[1:] if k in o.given]
    if kind == "backward_difference":
        if observer_keys:
            raise ValueError(f"{observer_keys} apply only to velocity='observer'")
        return BackwardDifference(dt)
    return HighGainObserver(
        dt,
        h1=o.get("h1", presets.OBSERVER_H1, _positive_or_vector),
        h2=o.get("h2", presets.OBSERVER_H2, _positive_or_vector),
        epsilon=o.get("epsilon", presets.OBSERVER_EPSILON, _positive),
        discretization=o.get("discretization", "euler", _disc_choice),
        allow_unstable=o.get("allow_unstable", False, _flag),
    )


def _flag(k: str, v: Any) -> bool:
    if not isinstance(v, bool | np.bool_):
        raise ValueError(f"{k} must be True or False, got {v!r}")
    return bool(v)


def _vel_choice(k: str, v: Any) -> str:
    return _choice(k, v, VELOCITY_SOURCES)


def _disc_choice(k: str, v: Any) -> str:
    return _choice(k, v, DISCRETIZATIONS)


def _positive(k: str, v: Any) -> float:
    return real_scalar(k, v, positive=True)


def _nonneg(k: str, v: Any) -> float:
    return real_scalar(k, v, nonneg=True)


def _positive_or_vector(k: str, v: Any) -> np.ndarray:
    return real_array(k, v, [(), (3,)], positive=True)


def _kp3(k: str, v: Any) -> np.ndarray:
    return _spd_matrix(k, v, 3)


def _gamma8(k: str, v: Any) -> np.ndarray:
    return _spd_matrix(k, v, 8)


def _grid_count(k: str, v: Any) -> int:
    return integer(k, v, 2)


def _excitation_threshold(k: str, v: Any) -> float:
    # λ_min ≤ trace/8 always, so a threshold above 1/8 could never pass.
    x = real_scalar(k, v)
    if not 0 < x <= 1 / 8:
        raise ValueError(f"{k} must be in (0, 1/8] (λ_min/trace of an 8×8 matrix), got {x}")
    return x


def _cac_law(o: _Overrides, dt: float, ofb: bool) -> CACLaw:
    bounds = o.get("theta_bounds", np.array(presets.THETA_BOUND), _bounds)
    theta0 = o.get("theta0", np.zeros(8), lambda k, v: _vector(k, v, 8))
    if np.any(np.abs(theta0) > bounds):
        raise ValueError(f"theta0 must lie inside ±theta_bounds {bounds}, got {theta0}")
    default_gamma = presets.GAMMA_OUTPUT_FEEDBACK if ofb else presets.GAMMA_STATE_FEEDBACK
    return CACLaw(
        kp=o.get("kp", np.array(presets.KP), _kp3),
        kd=o.get("kd", np.array(presets.KD), _kp3),
        gamma=o.get("gamma", np.array(default_gamma), _gamma8),
        dt=dt,
        theta0=theta0,
        bound=bounds,
    )


def _plant_theta(k: str, v: Any) -> np.ndarray:
    return validate_theta(_vector(k, v, 8), k)


def _bounds(k: str, v: Any) -> np.ndarray:
    arr = _vector(k, v, 8)
    if not np.all(arr > 0):
        raise ValueError(f"{k} must be > 0, got {v!r}")
    return arr


def _candidate_set(o: _Overrides) -> CandidateSet:
    if "candidates" in o.given:
        if "grid_count" in o.given:
            raise ValueError("give candidates or grid_count, not both")
        return o.get("candidates", None, lambda k, v: _candidates(v))
    return presets.paper_grid(o.get("grid_count", presets.GRID_COUNT, _grid_count))


def _instant(
    o: _Overrides,
    dt: float,
    ofb: bool,
    law: CACLaw,
    supervisor: type[InstantaneousSupervisor] = InstantaneousSupervisor,
    **extra: Any,
) -> InstantaneousSupervisor:
    """Algorithm 2 (``supervisor``: its class or a subclass taking the ``extra`` arguments)."""
    cands = _candidate_set(o)
    if (
        law.gamma.diagonal is None
        and isinstance(cands, CandidateGrid)
        and cands.n_candidates > BRUTE_FORCE_LIMIT
    ):
        raise ValueError(
            f"gamma is not diagonal: the nearest-candidate search on a grid of "
            f"{cands.n_candidates} points needs a diagonal Γ (at most {BRUTE_FORCE_LIMIT} points "
            "otherwise)"
        )
    model = o.get("prediction_model", DEFAULT_PREDICTION_MODEL, _model_choice)
    if model != "momentum" and "filter_bandwidth" in o.given:
        raise ValueError("filter_bandwidth applies only to prediction_model='momentum'")
    bandwidth = o.get("filter_bandwidth", DEFAULT_FILTER_BANDWIDTH, _positive)
    gate = o.get("gate", DEFAULT_GATE, _gate_choice)
    gate_keys = [k for k in ("excitation_threshold", "excitation_floor") if k in o.given]
    if gate != "identified" and gate_keys:
        raise ValueError(f"{gate_keys} apply only to gate='identified' (gate is {gate!r})")
    gate_values = {}
    if gate == "identified":
        gate_values = dict(
            excitation_threshold=o.get(
                "excitation_threshold", DEFAULT_EXCITATION_THRESHOLD, _excitation_threshold
            ),
            excitation_floor=o.get("excitation_floor", DEFAULT_EXCITATION_FLOOR, _nonneg),
        )
    return supervisor(
        candidates=cands,
        gamma=law.gamma,
        dwell=o.get("dwell", _default_dwell(ofb), _nonneg),
        dt=dt,
        prediction=make_prediction_model(model, dt, bandwidth),
        forgetting=o.get("forgetting", 0.0, _nonneg),
        theta_scale=law.bound,
        gate=gate,
        **gate_values,
        **extra,
    )


def _robust(o: _Overrides, dt: float, ofb: bool, law: CACLaw) -> InstantaneousSupervisor:
    """The robust multiple-model law (beyond the paper): Algorithm 2's regression and grid,
    per-parameter resets on a confidence bound (a list of candidates or a non-diagonal Γ is a
    ``ValueError`` of :class:`RobustSupervisor`)."""
    default = DEFAULT_CONFIDENCE_OFB if ofb else DEFAULT_CONFIDENCE
    confidence = o.get("confidence", default, _nonneg)
    return _instant(o, dt, ofb, law, RobustSupervisor, confidence=confidence)


def _gate_choice(k: str, v: Any) -> str:
    return _choice(k, v, GATES)


def _model_choice(k: str, v: Any) -> str:
    return _choice(k, v, PREDICTION_MODELS)


def _default_dwell(ofb: bool) -> float:
    return presets.DWELL_OUTPUT_FEEDBACK if ofb else presets.DWELL_STATE_FEEDBACK


def _prerouted(o: _Overrides, dt: float, ofb: bool, law: CACLaw) -> PreroutedSupervisor:
    cands = _candidate_set(o)
    if isinstance(cands, CandidateGrid):
        try:
            cands = cands.diagonal()
        except ValueError as err:
            raise ValueError(f"candidates: a grid for Alg. 1 needs equal counts ({err})") from None
    return PreroutedSupervisor(
        candidates=cands,
        dwell=o.get("dwell", _default_dwell(ofb), _nonneg),
        dt=dt,
        kp=law.kp,
        decay_rate=o.get("decay_rate", DEFAULT_DECAY_RATE, _nonneg),
        k_f=o.get("k_f", presets.K_F, _nonneg),
    )


def make_policy(name: str, dt: float = presets.CONTROL_PERIOD, **overrides: Any) -> Policy:
    """Build the fixed controller ``name`` (one of :data:`POLICY_NAMES`) at period ``dt`` [s].

    ``overrides`` replace defaults (accepted keys per name: :data:`ACCEPTED_OVERRIDES`; meaning,
    units and defaults in docs/controllers.md). ``computed_torque`` requires ``theta=`` (8,).
    The resolved settings are in the returned policy's ``config``. Raises ``ValueError`` for an
    unknown name, an unknown key or an invalid value, naming it.
    """
    if name not in POLICY_NAMES:
        raise ValueError(f"unknown policy name {name!r}; known: {list(POLICY_NAMES)}")
    dt = real_scalar("dt", dt, positive=True)
    o = _Overrides(name, overrides)
    ofb = name.endswith("_ofb")
    velocity = _velocity_source(o, dt, ofb)
    supervisor = None
    if name == "pd":
        law: Any = PDLaw(
            o.get("kp", np.array(presets.KP), _kp3), o.get("kd", np.array(presets.KD), _kp3)
        )
    elif name == "computed_torque":
        if "theta" not in overrides:
            raise ValueError("computed_torque needs theta=: the plant's θ (8,), SI")
        law = ComputedTorqueLaw(
            o.get("theta", None, _plant_theta),
            o.get("kp", np.array(CT_KP), _kp3),
            o.get("kd", np.array(CT_KD), _kp3),
        )
    else:
        law = _cac_law(o, dt, ofb)
        if name.startswith("mm_instant"):
            supervisor = _instant(o, dt, ofb, law)
        elif name.startswith("mm_robust"):
            supervisor = _robust(o, dt, ofb, law)
        elif name.startswith("mm_prerouted"):
            supervisor = _prerouted(o, dt, ofb, law)
    # PD and computed torque do not use λ (no S, no q̇_r), so they take no lambda0.
    uses_lambda = "lambda0" in ACCEPTED_OVERRIDES[name]
    lambda0 = o.get("lambda0", presets.LAMBDA0, _positive) if uses_lambda else presets.LAMBDA0
    return ControllerPolicy(velocity, law, lambda0, supervisor, dt=dt, name=name, config=o.resolved)


__all__ = [
    "ACCEPTED_OVERRIDES",
    "POLICY_DESCRIPTIONS",
    "POLICY_NAMES",
    "VELOCITY_SOURCES",
    "make_policy",
]
