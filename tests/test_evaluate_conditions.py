"""The conditions map: its cells (one axis at a time, both sides of a pair with the same
settings), its scenarios (the slice is part of the map), and its table and figure builders on
synthetic metrics."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

import phantom_mmac.cli as top_cli
from phantom_mmac.envs.plant import PlantConfig
from phantom_mmac.evaluate import cli, conditions
from phantom_mmac.evaluate.conditions import (
    AXES,
    MAP_CELLS,
    PAIRS,
    SLICE_CELLS,
    Cell,
    pair_specs,
    paired_change,
)
from phantom_mmac.evaluate.metrics import EVENT_WINDOW
from phantom_mmac.evaluate.scenarios import (
    DEFAULT_SCENARIOS,
    HELD_OUT_SEED_BASE,
    PAYLOAD_STEP_KG,
    PAYLOAD_STEP_TIME,
    SCENARIOS,
    PolicyRun,
)
from phantom_mmac.evaluate.statistics import interval_text
from phantom_mmac.policies import make_policy, presets

NOMINAL, RANDOMIZED, SLICE = (
    SCENARIOS["conditions_map_nominal"],
    SCENARIOS["conditions_map_randomized"],
    SCENARIOS["conditions_slice"],
)
ONE_AXIS = [c for c in MAP_CELLS if len(c.picks) == 1]


# ------------------------------------------------------------------------------ cells


def test_one_at_a_time_cells_vary_each_choice_alone_exactly_once():
    expected = {(a.name, c.label) for a in AXES for c in a.choices[1:]}
    assert sorted(c.picks[0] for c in ONE_AXIS) == sorted(expected)
    assert Cell() in MAP_CELLS and Cell().label == conditions.PAPER_LABEL
    assert len(set(MAP_CELLS)) == len(MAP_CELLS)


def test_paper_cell_runs_are_the_package_defaults():
    for feedback, names in PAIRS.items():
        specs = pair_specs(Cell(), feedback)
        assert [s["policy"] for s in specs] == list(names)
        assert all(s["overrides"] == {} and s["env_options"] == {} for s in specs)


def test_axes_touch_disjoint_settings():
    # a key set by two axes would make a 2-D cell ambiguous (which axis wins?)
    keys = []
    for axis in AXES:
        touched = set()
        for c in axis.choices:
            touched |= set(c.algorithm2) | set(c.both) | set(c.env_options)
            if c.gamma_factor != 1:
                touched.add("gamma")
        keys.append(touched)
    for i in range(len(keys)):
        for j in range(i + 1, len(keys)):
            assert not keys[i] & keys[j], (AXES[i].name, AXES[j].name)


def test_two_dimensional_slices_combine_both_choices():
    cell = Cell((("gate", "identified 3e-6"), ("gamma", "x10")))
    assert cell in MAP_CELLS
    mm, cac = pair_specs(cell, "output")
    gamma = 10 * float(presets.GAMMA_OUTPUT_FEEDBACK[0, 0])
    assert mm["overrides"] == {
        "gate": "identified",
        "excitation_threshold": 3e-6,
        "excitation_floor": 0.0,
        "gamma": gamma,
    }
    assert cac["overrides"] == {"gamma": gamma}
    assert cac["label"] == conditions.run_label("cac_ofb", Cell((("gamma", "x10"),)))


@pytest.mark.parametrize("cell", MAP_CELLS, ids=lambda c: c.label)
def test_both_sides_of_a_pair_get_the_same_settings(cell):
    for feedback in PAIRS:
        mm_spec, cac_spec = pair_specs(cell, feedback)
        assert mm_spec["env_options"] == cac_spec["env_options"]
        mm = make_policy(mm_spec["policy"], **mm_spec["overrides"])
        cac = make_policy(cac_spec["policy"], **cac_spec["overrides"])
        # every setting of CAC's (gains, Γ, θ̂(0), bounds, velocity source) is Algorithm 2's too
        for key, value in cac.config.items():
            np.testing.assert_array_equal(mm.config[key], value, err_msg=f"{cell.label}: {key}")
        # Γ is the feedback's paper Γ times the cell's factor
        factor = math.prod(c.gamma_factor for c in cell.choices())
        np.testing.assert_array_equal(cac.config["gamma"], factor * conditions_gamma(feedback))


def conditions_gamma(feedback: str) -> np.ndarray:
    return {"state": presets.GAMMA_STATE_FEEDBACK, "output": presets.GAMMA_OUTPUT_FEEDBACK}[
        feedback
    ]


def test_an_algorithm2_only_choice_leaves_the_cac_run_at_the_paper_setting():
    for cell in ONE_AXIS:
        (choice,) = cell.choices()
        for feedback in PAIRS:
            mm, cac = pair_specs(cell, feedback)
            if choice.shared:
                assert cac["label"] != conditions.run_label(PAIRS[feedback][1], Cell())
            else:
                assert cac == pair_specs(Cell(), feedback)[1]
                assert mm["overrides"] == dict(choice.algorithm2)


def test_cells_reject_defaults_unknown_choices_and_disorder():
    with pytest.raises(ValueError, match="default"):
        Cell((("gamma", "x1"),))
    with pytest.raises(ValueError, match="no choice"):
        Cell((("gamma", "x3"),))
    with pytest.raises(ValueError, match="order"):
        Cell((("gamma", "x10"), ("gate", "identified 1e-5")))
    with pytest.raises(ValueError, match="feedback"):
        pair_specs(Cell(), "both")


def test_friction_choices_equal_an_env_built_with_that_friction():
    cfg = PlantConfig()
    built = {
        "off": {"friction": False},
        "x2": {
            "viscous": tuple(2 * v for v in cfg.viscous),
            "coulomb": tuple(2 * v for v in cfg.coulomb),
        },
    }
    axis = conditions.AXIS_BY_NAME["friction"]
    for label, kwargs in built.items():
        options = dict(axis.choice(label).env_options)
        q = []
        for env_kwargs, opts in ((kwargs, None), ({}, options)):
            env = gym.make("PhantomTracking-v1", duration=0.1, **env_kwargs)
            policy = make_policy("cac")
            obs, _ = env.reset(seed=0, options=opts)
            trace = []
            for _ in range(20):
                action, _ = policy.predict(obs)
                obs, *_, info = env.step(action)
                trace.append(info["q"])
            q.append(np.array(trace))
        np.testing.assert_array_equal(q[0], q[1], err_msg=label)


# -------------------------------------------------------------------------- scenarios


def test_scenarios_play_the_cells_runs():
    for sc, cells in ((NOMINAL, MAP_CELLS), (RANDOMIZED, MAP_CELLS), (SLICE, SLICE_CELLS)):
        labels = [r.label for r in sc.runs]
        assert len(labels) == len(set(labels))
        for cell in cells:
            for feedback in PAIRS:
                for spec in pair_specs(cell, feedback):
                    assert PolicyRun(**spec) in sc.runs, (sc.name, spec["label"])


def test_the_slice_is_part_of_the_map():
    assert set(SLICE_CELLS) < set(MAP_CELLS)
    assert all(run in NOMINAL.runs for run in SLICE.runs) and len(SLICE.runs) < len(NOMINAL.runs)
    assert (SLICE.env_id, SLICE.duration, SLICE.period) == (
        NOMINAL.env_id,
        NOMINAL.duration,
        NOMINAL.period,
    )


def test_randomized_plants_use_their_own_seeds():
    seeds = RANDOMIZED.seeds()
    assert seeds == list(range(20_000, 20_000 + conditions.RANDOMIZED_PLANTS))
    assert len(seeds) >= 20
    held_out = set(range(HELD_OUT_SEED_BASE, HELD_OUT_SEED_BASE + 50))
    assert not held_out & set(seeds)


def test_the_payload_step_is_claim_9s_and_its_window_follows_it():
    # on the nominal plant the step cell is the payload_step scenario's setting
    assert (conditions.STEP_TIME, conditions.STEP_PAYLOAD) == (PAYLOAD_STEP_TIME, PAYLOAD_STEP_KG)
    for sc in (NOMINAL, RANDOMIZED, SLICE):
        assert sc.event_time == conditions.STEP_TIME  # the *_after_event window starts there
        assert conditions.STEP_TIME + EVENT_WINDOW <= sc.duration


def test_the_full_map_is_opt_in_and_the_slice_is_in_the_default_run():
    assert "conditions_slice" in DEFAULT_SCENARIOS
    assert not {NOMINAL.name, RANDOMIZED.name} & set(DEFAULT_SCENARIOS)
    default = cli.select_scenarios(top_cli.build_parser().parse_args(["evaluate"]))
    assert [s.name for s in default] == list(DEFAULT_SCENARIOS)
    args = top_cli.build_parser().parse_args(
        ["evaluate", "--scenario", "conditions_map", "--policy", "cac"]
    )
    chosen = cli.select_scenarios(args)
    assert [s.name for s in chosen] == [NOMINAL.name, RANDOMIZED.name]
    assert {r.policy for s in chosen for r in s.runs} == {"cac"}


# ------------------------------------------------------------------ table and figure


def _metrics(rms, peak, last=None, diverged=None):
    """Per-plant metrics: the scalar ones at ``rms``, the per-joint ones at ``peak``."""
    rms = np.asarray(rms, dtype=float)
    n = rms.shape[0]
    return {
        "rms_error_norm": rms,
        "effort_transient": rms,
        "peak_error_transient": np.asarray(peak, dtype=float),
        "joint_oscillation": np.asarray(peak, dtype=float),
        "rms_error_norm_after_event": np.asarray(rms if last is None else last, dtype=float),
        "theta_ls_since": np.full(n, 0.3),
        "diverged": np.zeros(n) if diverged is None else np.asarray(diverged, dtype=float),
    }


def test_paired_change_equals_an_independent_computation():
    a = _metrics([1.0, 3.0, 2.0], [[0.1, 0.3, 0.2], [0.2, 0.2, 0.2], [0.5, 0.1, 0.1]])
    b = _metrics([2.0, 2.0, 2.0], [[0.2, 0.1, 0.1], [0.1, 0.4, 0.1], [0.1, 0.1, 0.1]])
    rms = paired_change(a, b, "rms_error_norm")
    assert rms.change == pytest.approx(((1 / 2 - 1) + (3 / 2 - 1) + (2 / 2 - 1)) / 3)
    assert (rms.better, rms.n, rms.diverged) == (1, 3, 0)  # equal is not better
    peak = paired_change(a, b, "peak_error_transient")  # max over joints per plant
    assert peak.change == pytest.approx(((0.3 / 0.2 - 1) + (0.2 / 0.4 - 1) + (0.5 / 0.1 - 1)) / 3)
    assert peak.better == 1


def test_the_sign_flips_when_the_numbers_do():
    rng = np.random.default_rng(20_000)
    for _ in range(20):
        x, y = rng.uniform(0.01, 1.0, size=(2, 1))
        c = paired_change(_metrics(x, x), _metrics(y, y), "rms_error_norm")
        swapped = paired_change(_metrics(y, y), _metrics(x, x), "rms_error_norm")
        assert np.sign(c.change) == -np.sign(swapped.change) == np.sign(x[0] - y[0])
        assert c.better + swapped.better == 1
    smaller = paired_change(_metrics([1, 2], [1, 2]), _metrics([2, 3], [2, 3]), "rms_error_norm")
    larger = paired_change(_metrics([2, 3], [2, 3]), _metrics([1, 2], [1, 2]), "rms_error_norm")
    assert smaller.change < 0 < larger.change
    assert (smaller.better, larger.better) == (2, 0)


def _bootstrap(r: np.ndarray) -> tuple[float, float]:
    """The 95 % percentile interval of the mean of ``r``, straight from numpy's generator
    (seed 0, 10 000 resamples: the statistics module's defaults)."""
    draws = np.random.default_rng(0).integers(0, r.size, size=(10_000, r.size))
    lo, hi = np.quantile(r[draws].mean(axis=1), [0.025, 0.975])
    return float(lo), float(hi)


def test_paired_change_has_the_interval_and_p_value_of_a_direct_computation():
    rng = np.random.default_rng(4)
    b = rng.uniform(0.5, 1.5, size=20)
    a = b * rng.uniform(0.5, 1.1, size=20)
    ones = np.ones((20, 3))
    c = paired_change(_metrics(a, ones), _metrics(b, ones), "rms_error_norm")
    r = a / b - 1
    assert (c.ci_low, c.ci_high) == pytest.approx(_bootstrap(r), rel=1e-12)
    assert c.p_value == pytest.approx(stats.wilcoxon(r).pvalue, rel=1e-12)
    one = paired_change(_metrics([0.5], ones[:1]), _metrics([1.0], ones[:1]), "rms_error_norm")
    assert math.isnan(one.ci_low) and math.isnan(one.p_value) and one.holds and one.holds_old_rule


def test_a_cell_holds_by_the_interval_where_the_old_rule_reads_every_plant():
    b = np.ones(20)
    ones = np.ones((20, 3))
    # 19 plants 30 % better, one 2 % worse: the interval is far below −5 %, not every plant
    a = np.r_[np.full(19, 0.7), 1.02]
    c = paired_change(_metrics(a, ones), _metrics(b, ones), "rms_error_norm")
    assert c.holds and not c.holds_old_rule and c.ci_high < -0.2
    # every plant better, the mean 6.5 % better, half of them by 1 %: the old rule holds, the
    # interval reaches above −5 %
    a = np.tile([0.99, 0.88], 10)
    c = paired_change(_metrics(a, ones), _metrics(b, ones), "rms_error_norm")
    assert c.holds_old_rule and not c.holds and c.ci_low < -0.05 < c.ci_high


def test_paired_change_counts_divergences_and_needs_the_same_plants():
    a = _metrics([1.0, 1.0], [1.0, 1.0], diverged=[0, 1])
    b = _metrics([2.0, 2.0], [2.0, 2.0], diverged=[1, 1])
    assert paired_change(a, b, "rms_error_norm").diverged == 2
    with pytest.raises(ValueError, match="same plants"):
        paired_change(_metrics([1.0], [1.0]), b, "rms_error_norm")


def _synthetic_results():
    """Metrics of the slice's runs: Algorithm 2 at 0.8× CAC (state) and 1.25× (output) on the
    nominal plant; on 4 randomized plants only the paper's cell: 0.6× on 3, 2× on one."""
    nominal, randomized = {}, {}
    for feedback, factor in (("state", 0.8), ("output", 1.25)):
        for cell in SLICE_CELLS:
            mm, cac = pair_specs(cell, feedback)
            nominal[cac["label"]] = _metrics([0.02], [0.04])
            nominal[mm["label"]] = _metrics([0.02 * factor], [0.04 * factor])
        mm, cac = pair_specs(Cell(), feedback)
        randomized[cac["label"]] = _metrics([1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0])
        randomized[mm["label"]] = _metrics([0.6, 0.6, 0.6, 2.0], [1.0, 1.0, 1.0, 1.0])
    return {"nominal": nominal, "randomized": randomized}


def test_rows_table_and_heatmap_carry_the_same_changes():
    rows = conditions.map_rows(_synthetic_results())
    assert [r["cell"] for r in rows] == [c.label for c in SLICE_CELLS]
    paper = rows[0]["feedback"]
    assert paper["state"]["nominal"]["rms_error_norm"].change == pytest.approx(-0.2)
    assert paper["output"]["nominal"]["rms_error_norm"].change == pytest.approx(0.25)
    rand = paper["state"]["randomized"]["rms_error_norm"]
    assert rand.change == pytest.approx((3 * -0.4 + 1.0) / 4) and rand.better == 3
    assert "randomized" not in rows[1]["feedback"]["state"]  # not played there
    text = conditions.map_markdown(rows)
    # nominal: −20 % on the one plant holds (bold); randomized: r = −0.4, −0.4, −0.4, +1.0 on
    # the scalar metrics (interval from a direct bootstrap), 0 on the per-joint ones
    interval = interval_text(*_bootstrap(np.array([-0.4] * 3 + [1.0])))
    scalar = f"5.0 % lower {interval} (3/4)"  # one decimal below 10 %
    joints = "equal [equal to equal] (0/4)"
    row = (
        "| paper | 0.30 | **20 % lower** | **20 % lower** | **20 % lower** | **20 % lower** | "
        f"**20 % lower** | 0.30 | {scalar} | {joints} | {scalar} | {joints} | {scalar} |"
    )
    assert row in text
    assert "| paper | 0.30 | 25 % higher | 25 % higher | 25 % higher | 25 % higher |" in text
    panels = conditions.heatmap_panels(rows)
    (state, labels, columns), (output, _, _) = panels.values()
    assert labels == [c.label for c in SLICE_CELLS] and len(columns) == 10
    np.testing.assert_allclose(state[:, :5], -0.2)
    np.testing.assert_allclose(output[:, :5], 0.25)
    np.testing.assert_allclose(state[0, 5:], [-0.05, 0.0, -0.05, 0.0, -0.05])
    assert np.isnan(state[1:, 5:]).all()
    doc = conditions.map_json(rows)
    assert doc[0]["feedback"]["state"]["randomized"]["rms_error_norm"]["better"] == 3


def test_the_heatmap_is_a_png():
    png = conditions.map_figure(conditions.map_rows(_synthetic_results()))
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_plant_sets_prefer_the_full_map_over_the_slice():
    class R:
        def __init__(self, scenario, label, value):
            self.scenario, self.label, self.metrics = scenario, label, {"x": value}

    found = conditions.metrics_by_plant_set(
        [R("conditions_slice", "a", 1), R("conditions_map_nominal", "a", 2), R("other", "a", 3)]
    )
    assert found == {"nominal": {"a": {"x": 2}}}


def test_the_summary_entry_follows_the_schema():
    import json

    import jsonschema

    from phantom_mmac.evaluate.report import SCHEMA_PATH

    full = json.loads(SCHEMA_PATH.read_text())
    schema = {**full["properties"]["conditions_map"], "$defs": full["$defs"]}
    doc = conditions.map_json(conditions.map_rows(_synthetic_results()))
    jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)
    doc[0]["feedback"]["state"]["nominal"]["rms_error_norm"]["better"] = -1
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)


def test_a_run_folder_of_the_slice_has_the_map_table_figure_and_summary_entry(tmp_path):
    import json

    from phantom_mmac.evaluate import report
    from phantom_mmac.evaluate.metrics import METRICS
    from phantom_mmac.evaluate.runner import RunResult

    results = []
    for label, metrics in _synthetic_results()["nominal"].items():
        full = {
            k: np.full((1, 3) if per_joint else 1, 0.01) for k, (per_joint, _, _) in METRICS.items()
        }
        full.update(metrics)
        results.append(RunResult("conditions_slice", label, [0], full, {}, [""], 0.0))
    config = {"command": "test", "scenarios": [], "seeds": {}, "workers": 1}
    summary = report.write_run_folder(tmp_path, [SLICE], results, [], config, "test")
    text = (tmp_path / "report.md").read_text()
    assert "## Conditions map" in text
    assert "| paper | 0.30 | **20 % lower** | **20 % lower** |" in text
    assert "![conditions_map.png](figures/conditions_map.png)" in text
    assert (tmp_path / "figures" / "conditions_map.png").read_bytes()[:4] == b"\x89PNG"
    entry = json.loads((tmp_path / "summary.json").read_text())["conditions_map"]
    assert entry == summary["conditions_map"]
    assert entry[0]["feedback"]["output"]["nominal"]["rms_error_norm"]["change"] == pytest.approx(
        0.25
    )
