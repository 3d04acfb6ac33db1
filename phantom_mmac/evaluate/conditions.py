"""The conditions map: where Theorem 2 / Theorem 3 (Algorithm 2) beat CAC / CAOFB, over the
choices the paper leaves open.

The map is one-factor-at-a-time around the paper's setting — each :class:`Axis` varied alone,
every other axis at its first (default) choice — plus two 2-D slices: when θ_LS is first used
× Γ (the pair that decides whether a reset can still help when it comes), and forgetting × a
payload step (whether a step change is re-identified, claim 9). A :class:`Cell` is one such
combination of choices; in each cell two pairs of runs play the same plants with the same
non-policy settings: ``mm_instant`` against ``cac`` (claim 1) and ``mm_instant_ofb`` against
``cac_ofb`` (claim 3). A choice that changes only Algorithm 2 (its gate, prediction model, grid,
forgetting) leaves the CAC side at the cell's other settings, so CAC runs are shared by cells.

Per cell and plant the comparison is the paired relative change a/b − 1 of Algorithm 2 (a)
against its CAC (b), averaged over the plants, and the number of plants on which a < b.
Negative: Algorithm 2 is better. On several plants it has a bootstrap 95 % interval and a
Wilcoxon p-value (``statistics.compare_paired``), and a cell *holds* by the claims' rule
(``claims.py``): the interval (one plant: the change) lies wholly below −``claims.MARGIN``;
``holds_old_rule`` is the rule before the intervals (mean below −``MARGIN``, better on every
plant).

This module holds no scenario: ``scenarios.py`` builds the ``conditions_*`` scenarios from
:func:`run_specs`. Results are read as ``metrics[plant_set][run_label][metric]``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.evaluate import statistics
from phantom_mmac.evaluate.claims import MARGIN, REPRODUCED, compare_smaller
from phantom_mmac.evaluate.metrics import EVENT_WINDOW
from phantom_mmac.evaluate.oscillation import OSCILLATION_CUTOFF
from phantom_mmac.policies import presets

#: feedback -> (Algorithm 2, its CAC): Theorem 2 against CAC, Theorem 3 against CAOFB
PAIRS: dict[str, tuple[str, str]] = {
    "state": ("mm_instant", "cac"),
    "output": ("mm_instant_ofb", "cac_ofb"),
}
FEEDBACK_TITLES = {
    "state": "Theorem 2 (mm_instant) against CAC",
    "output": "Theorem 3 (mm_instant_ofb) against CAOFB (cac_ofb)",
}
DEFAULT_GAMMA = {  # scalar Γ [θ-unit²/J] of each feedback's paper setting
    "state": float(presets.GAMMA_STATE_FEEDBACK[0, 0]),
    "output": float(presets.GAMMA_OUTPUT_FEEDBACK[0, 0]),
}
# The payload step of claim 9's payload_step scenario (+50 g at 12 s, tested equal): on the
# nominal plant the map's step cell is that scenario's setting.
STEP_TIME = 12.0  # s
STEP_PAYLOAD = 0.05  # kg, from 0
#: (metric, column title); per-joint metrics are reduced by their max over joints. The window
#: after the event is claim 9's: in a cell without the step, the same window without it.
COMPARED_METRICS: tuple[tuple[str, str], ...] = (
    ("rms_error_norm", "RMS ‖e‖"),
    ("peak_error_transient", "peak e, 1st period"),
    ("effort_transient", "∫‖τ‖²dt, 1st period"),
    ("joint_oscillation", f"e above {OSCILLATION_CUTOFF:g} Hz"),
    ("rms_error_norm_after_event", f"RMS ‖e‖, {STEP_TIME:g}–{STEP_TIME + EVENT_WINDOW:g} s"),
)
#: plant set -> the scenarios that play it, the first present wins
PLANT_SETS: dict[str, tuple[str, ...]] = {
    "nominal": ("conditions_map_nominal", "conditions_slice"),
    "randomized": ("conditions_map_randomized",),
}
RANDOMIZED_SEED_BASE = 20_000  # the map's own plants: seeds 20000 … (never the held-out 10000 …)
RANDOMIZED_PLANTS = 20
PAPER_LABEL = "paper"


@dataclasses.dataclass(frozen=True)
class Choice:
    """One value of an axis and what it changes (SI units). A choice changes Algorithm 2 only
    (``algorithm2``) or both runs of a pair (everything else)."""

    label: str
    algorithm2: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    both: Mapping[str, Any] = dataclasses.field(default_factory=dict)  # policy overrides
    gamma_factor: float = 1.0  # Γ of both runs: this × the feedback's paper Γ
    env_options: Mapping[str, Any] = dataclasses.field(default_factory=dict)  # reset options

    @property
    def shared(self) -> bool:
        """Whether the choice changes the CAC run too."""
        return bool(self.both or self.env_options) or self.gamma_factor != 1


@dataclasses.dataclass(frozen=True)
class Axis:
    """One open choice; ``choices[0]`` is the paper's reading (the package default)."""

    name: str
    title: str
    choices: tuple[Choice, ...]

    def choice(self, label: str) -> Choice:
        for c in self.choices:
            if c.label == label:
                return c
        raise ValueError(
            f"axis {self.name!r} has no choice {label!r}; accepted: "
            f"{[c.label for c in self.choices]}"
        )


AXES: tuple[Axis, ...] = (
    Axis(
        "gate",
        "when θ_LS is first used (gate)",
        (
            Choice("wellposed"),  # ξ numerically invertible: ≈0.3 s on the nominal plant
            Choice(
                "identified 1e-6",
                {"gate": "identified", "excitation_threshold": 1e-6, "excitation_floor": 0.0},
            ),
            Choice(
                "identified 3e-6",
                {"gate": "identified", "excitation_threshold": 3e-6, "excitation_floor": 0.0},
            ),
            Choice("identified 1e-5", {"gate": "identified"}),  # the identification gate's defaults
        ),
    ),
    Axis(
        "prediction",
        "prediction model",
        (Choice("momentum"), Choice("paper", {"prediction_model": "paper"})),
    ),
    Axis(
        "grid",
        "grid values per parameter",
        (Choice("11"), Choice("21", {"grid_count": 21}), Choice("41", {"grid_count": 41})),
    ),
    Axis(
        "gamma",
        "Γ (both controllers)",
        (Choice("x1"), Choice("x0.1", gamma_factor=0.1), Choice("x10", gamma_factor=10.0)),
    ),
    Axis(
        "theta0",
        "θ̂(0) (both controllers)",
        (
            Choice("0"),
            Choice("nominal/2", both={"theta0": tuple(float(v) for v in NOMINAL_THETA / 2)}),
        ),
    ),
    Axis(
        "friction",
        "plant friction",
        (
            # a friction factor from t = 0: bit-identical to building the env with the
            # coefficients scaled (or friction=False), and a reset option, so per run
            Choice("nominal"),
            Choice("off", env_options={"friction_schedule": ((0.0, 0.0),)}),
            Choice("x2", env_options={"friction_schedule": ((0.0, 2.0),)}),
        ),
    ),
    Axis(
        "delay",
        "actuation delay [samples]",
        (Choice("0"), Choice("1", env_options={"delay": 1})),
    ),
    Axis(
        "forgetting",
        "forgetting of the regression [1/s]",
        (
            Choice("0"),  # the paper's ξ
            Choice("0.1", {"forgetting": 0.1}),
            Choice("0.3", {"forgetting": 0.3}),
            Choice("1", {"forgetting": 1.0}),
        ),
    ),
    Axis(
        "step",
        f"payload step at {STEP_TIME:g} s",
        (
            Choice("none"),
            Choice(
                f"+{STEP_PAYLOAD * 1000:.0f} g",
                env_options={"payload": 0.0, "payload_schedule": ((STEP_TIME, STEP_PAYLOAD),)},
            ),
        ),
    ),
)
AXIS_BY_NAME: dict[str, Axis] = {a.name: a for a in AXES}


@dataclasses.dataclass(frozen=True)
class Cell:
    """A combination of choices: ``picks`` are ``(axis name, choice label)`` pairs of the axes
    not at their default, in the order of :data:`AXES`."""

    picks: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        names = [name for name, _ in self.picks]
        order = [a.name for a in AXES if a.name in names]
        if names != order or len(set(names)) != len(names):
            raise ValueError(
                f"picks must name distinct axes in the order {[a.name for a in AXES]}, "
                f"got {names}"
            )
        for name, label in self.picks:
            if name not in AXIS_BY_NAME:
                raise ValueError(f"unknown axis {name!r}; accepted: {list(AXIS_BY_NAME)}")
            if AXIS_BY_NAME[name].choices[0].label == label:
                raise ValueError(f"axis {name!r}: {label!r} is the default, leave it out")
            AXIS_BY_NAME[name].choice(label)

    @property
    def label(self) -> str:
        return ", ".join(f"{n}={v}" for n, v in self.picks) or PAPER_LABEL

    def choices(self) -> list[Choice]:
        return [AXIS_BY_NAME[n].choice(v) for n, v in self.picks]

    def shared_part(self) -> Cell:
        """The cell as the CAC run sees it: only the choices that change CAC."""
        return Cell(tuple(p for p, c in zip(self.picks, self.choices(), strict=True) if c.shared))


def one_at_a_time() -> list[Cell]:
    """The paper's setting and every other choice of every axis alone."""
    return [Cell()] + [Cell(((a.name, c.label),)) for a in AXES for c in a.choices[1:]]


def slice_2d(first: str, second: str) -> list[Cell]:
    """Every pair of non-default choices of two axes (``first`` before ``second`` in AXES)."""
    a, b = AXIS_BY_NAME[first], AXIS_BY_NAME[second]
    pairs = [(ca.label, cb.label) for ca in a.choices[1:] for cb in b.choices[1:]]
    return [Cell(((a.name, va), (b.name, vb))) for va, vb in pairs]


MAP_CELLS: tuple[Cell, ...] = (
    *one_at_a_time(),
    *slice_2d("gate", "gamma"),
    *slice_2d("forgetting", "step"),
)
# The slice in the default evaluate (nominal plant): the paper's setting; the identification
# gate (θ_LS first used at 4.3 s, the earlier releases' verdict on claim 1); Γ ×10, where
# claim 1 turns; the payload step with the paper's ξ and with the forgetting that decides claim 9.
_STEP = f"+{STEP_PAYLOAD * 1000:.0f} g"
SLICE_CELLS: tuple[Cell, ...] = (
    Cell(),
    Cell((("gate", "identified 1e-5"),)),
    Cell((("gamma", "x10"),)),
    Cell((("step", _STEP),)),
    Cell((("forgetting", "1"), ("step", _STEP))),
)


def _merged(parts: Iterable[Mapping[str, Any]], what: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for part in parts:
        clash = sorted(set(out) & set(part))
        if clash:  # two axes setting one key would make the map's cells ambiguous
            raise ValueError(f"two choices of a cell set the same {what} {clash}")
        out.update(part)
    return out


def pair_specs(cell: Cell, feedback: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The two runs of ``cell`` for ``feedback`` ("state" or "output") as keyword arguments of
    ``scenarios.PolicyRun``: (Algorithm 2, its CAC). Both get the same CAC settings and reset
    options; Algorithm 2 gets its own overrides on top."""
    if feedback not in PAIRS:
        raise ValueError(f"feedback must be one of {list(PAIRS)}, got {feedback!r}")
    mm, cac = PAIRS[feedback]
    choices = cell.choices()
    both = _merged((c.both for c in choices), "override")
    factor = math.prod(c.gamma_factor for c in choices)
    if factor != 1:
        both["gamma"] = factor * DEFAULT_GAMMA[feedback]
    common = {"env_options": _merged((c.env_options for c in choices), "reset option")}
    alg2 = _merged([*(c.algorithm2 for c in choices), both], "override")
    return (
        {"label": run_label(mm, cell), "policy": mm, "overrides": alg2, **common},
        {"label": run_label(cac, cell.shared_part()), "policy": cac, "overrides": both, **common},
    )


def run_label(policy: str, cell: Cell) -> str:
    return f"{policy} | {cell.label}"


def run_specs(cells: Sequence[Cell]) -> list[dict[str, Any]]:
    """The distinct runs of ``cells`` (both feedbacks), in order; a CAC run shared by cells
    appears once."""
    out: dict[str, dict[str, Any]] = {}
    for feedback in PAIRS:
        for cell in cells:
            for spec in pair_specs(cell, feedback):
                out.setdefault(spec["label"], spec)
    return list(out.values())


# --------------------------------------------------------------------------------------------
# The comparison, its table and its figure.
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Comparison:
    """Algorithm 2 (a) against its CAC (b) on the same plants for one metric."""

    change: float  # mean over plants of a_i / b_i − 1 (negative: Algorithm 2 smaller)
    better: int  # plants with a_i < b_i
    n: int  # plants
    diverged: int  # plants on which either run diverged
    ci_low: float  # bootstrap 95 % interval of ``change`` (NaN on one plant)
    ci_high: float
    p_value: float  # Wilcoxon signed-rank (NaN on one plant)
    holds: bool  # the interval (one plant: the change) wholly below −MARGIN
    holds_old_rule: bool  # the change below −MARGIN and a_i < b_i on every plant

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _per_plant(values: np.ndarray) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return v.max(axis=-1) if v.ndim == 2 else v


def paired_change(
    a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray], metric: str
) -> Comparison:
    """Compare per-episode metrics ``a[metric]`` and ``b[metric]``, shape (n,) or (n, 3),
    episode i of both on the same plant."""
    va, vb = _per_plant(a[metric]), _per_plant(b[metric])
    if va.shape != vb.shape:
        raise ValueError(f"paired runs need the same plants, got {va.shape} and {vb.shape}")
    diverged = (np.asarray(a["diverged"]) > 0) | (np.asarray(b["diverged"]) > 0)
    c = statistics.compare_paired(va, vb)  # its (a − b)/|b| is a/b − 1: the metrics are ≥ 0
    several = c.n > 1
    return Comparison(
        change=c.mean_relative,
        better=int(np.sum(va < vb)),
        n=int(va.size),
        diverged=int(diverged.sum()),
        ci_low=c.ci[0] if several else math.nan,
        ci_high=c.ci[1] if several else math.nan,
        p_value=c.p_value,
        holds=statistics.beyond_margin(c.ci, MARGIN) == statistics.BETTER,
        holds_old_rule=compare_smaller(va, vb)[0] == REPRODUCED,
    )


Metrics = Mapping[str, Mapping[str, Mapping[str, Mapping[str, np.ndarray]]]]


def map_rows(metrics: Metrics, cells: Sequence[Cell] = MAP_CELLS) -> list[dict[str, Any]]:
    """Per cell that has both runs of a pair in some plant set: its label, and per feedback and
    plant set the mean first use of θ_LS [s] and a :class:`Comparison` per compared metric.

    ``metrics[plant_set][run_label][metric]`` holds per-episode values."""
    rows = []
    for cell in cells:
        row: dict[str, Any] = {"cell": cell.label, "feedback": {}}
        for feedback in PAIRS:
            mm, cac = (spec["label"] for spec in pair_specs(cell, feedback))
            sets = {}
            for plant_set, runs in metrics.items():
                if mm in runs and cac in runs:
                    sets[plant_set] = {
                        "theta_ls_since": float(np.nanmean(runs[mm]["theta_ls_since"]))
                        if np.isfinite(runs[mm]["theta_ls_since"]).any()
                        else float("nan"),
                        **{m: paired_change(runs[mm], runs[cac], m) for m, _ in COMPARED_METRICS},
                    }
            if sets:
                row["feedback"][feedback] = sets
        if row["feedback"]:
            rows.append(row)
    return rows


def metrics_by_plant_set(
    results: Iterable[Any],
) -> dict[str, dict[str, Mapping[str, np.ndarray]]]:
    """``metrics[plant_set][run_label]`` from evaluate results (objects with ``scenario``,
    ``label`` and ``metrics``), for the plant sets of :data:`PLANT_SETS` that were played."""
    by_scenario: dict[str, dict[str, Mapping[str, np.ndarray]]] = {}
    for r in results:
        by_scenario.setdefault(r.scenario, {})[r.label] = r.metrics
    out = {}
    for plant_set, names in PLANT_SETS.items():
        found = next((by_scenario[n] for n in names if n in by_scenario), None)
        if found is not None:
            out[plant_set] = found
    return out


def _percent(c: Comparison, with_count: bool) -> str:
    """``32 % lower``, bold where the cell holds by the claims' rule; with ``with_count`` its
    interval and the plants on which Algorithm 2 is better:
    ``**32 % lower** [36 % lower to 28 % lower] (19/20)``."""
    if not math.isfinite(c.change):
        return "—"
    words = statistics.change_text(c.change)
    text = f"**{words}**" if c.holds else words
    if with_count:
        if math.isfinite(c.ci_low):
            text += " " + statistics.interval_text(c.ci_low, c.ci_high)
        text += f" ({c.better}/{c.n})"
    if c.diverged:
        text += f" †{c.diverged}"
    return text


def _plant_sets(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The plant sets that some row has, in the order of PLANT_SETS."""
    present = {p for r in rows for sets in r["feedback"].values() for p in sets}
    return [p for p in PLANT_SETS if p in present]


def map_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """Two Markdown tables (state feedback, output feedback): per cell and plant set the paired
    relative change of Algorithm 2 against CAC, and how many plants it is better on."""
    if not rows:
        return ""
    plant_sets = _plant_sets(rows)
    parts = [
        "\n## Conditions map: where Theorem 2 / Theorem 3 beat CAC / CAOFB\n",
        "Algorithm 2's value (a) against CAC's (b) on the same plants with the same settings: "
        "the mean over plants of a/b − 1, as a lower or higher than b (lower: Algorithm 2 "
        "better); in brackets its bootstrap 95 % confidence interval; **bold**: Algorithm 2 is "
        f"better by the claims' rule (the interval, on one plant the change, wholly more than "
        f"{MARGIN:.0%} lower); (k/n): "
        "better on k of n plants; †k: k plants diverged on one side. The window "
        f"{STEP_TIME:g}–{STEP_TIME + EVENT_WINDOW:g} s is the {EVENT_WINDOW:g} s after the "
        "payload step in the cells with one (claim 9), the same window without a step elsewhere. "
        "θ_LS: mean time it was first used.",
    ]
    for feedback, title in FEEDBACK_TITLES.items():
        head = ["cell"]
        for p in plant_sets:
            head += [f"θ_LS {p} [s]"] + [f"{t}, {p}" for _, t in COMPARED_METRICS]
        lines = [f"\n### {title}\n", "| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
        for row in rows:
            sets = row["feedback"].get(feedback)
            if not sets:
                continue
            cells = [row["cell"]]
            for p in plant_sets:
                if p not in sets:
                    cells += ["—"] * (1 + len(COMPARED_METRICS))
                    continue
                since = sets[p]["theta_ls_since"]
                cells.append(f"{since:.2f}" if math.isfinite(since) else "never")
                cells += [_percent(sets[p][m], p != "nominal") for m, _ in COMPARED_METRICS]
            lines.append("| " + " | ".join(cells) + " |")
        parts.append("\n".join(lines))
    return "\n".join(parts) + "\n"


def heatmap_panels(
    rows: Sequence[Mapping[str, Any]],
) -> dict[str, tuple[np.ndarray, list[str], list[str]]]:
    """Per feedback title: the matrix (cells × (plant set, metric)) of relative changes, its
    row labels and column labels (NaN where a cell was not played)."""
    plant_sets = _plant_sets(rows)
    # one line per part of a column title: the figure's columns are narrow
    columns = [
        (p, m, "\n".join([*t.split(", "), p])) for p in plant_sets for m, t in COMPARED_METRICS
    ]
    panels = {}
    for feedback, title in FEEDBACK_TITLES.items():
        kept = [r for r in rows if feedback in r["feedback"]]
        values = np.full((len(kept), len(columns)), np.nan)
        for i, row in enumerate(kept):
            sets = row["feedback"][feedback]
            for j, (p, m, _) in enumerate(columns):
                if p in sets:
                    values[i, j] = sets[p][m].change
        if kept:
            panels[title] = (values, [r["cell"] for r in kept], [c[2] for c in columns])
    return panels


def map_json(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``rows`` with plain numbers (NaN as None), for summary.json."""

    def plain(x: Any) -> Any:
        if isinstance(x, Comparison):
            return plain(x.as_dict())
        if isinstance(x, Mapping):
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, float) and not math.isfinite(x):
            return None
        return x

    return [plain(r) for r in rows]


FIGURE_TITLE = (
    "Where Theorem 2 / Theorem 3 beats CAC / CAOFB (paired relative change; green: Algorithm 2 "
    "smaller)"
)


def rows_of(results: Iterable[Any]) -> list[dict[str, Any]]:
    """:func:`map_rows` of evaluate results (empty if no conditions scenario was run)."""
    return map_rows(metrics_by_plant_set(results))


def map_figure(rows: Sequence[Mapping[str, Any]]) -> bytes:
    """The heat map of :func:`heatmap_panels` as PNG bytes."""
    # matplotlib only when a figure is drawn: scenarios.py imports this module
    from phantom_mmac.evaluate.figures import relative_change_heatmap

    return relative_change_heatmap(
        heatmap_panels(rows), FIGURE_TITLE, group_size=len(COMPARED_METRICS)
    )
