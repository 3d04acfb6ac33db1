"""Everything an evaluation writes: summary.json (schema in ``summary.schema.json``),
summary.csv, report.md, per-run traces (.npz), PNG figures and the resolved configuration.
Every file is written atomically (temporary file in the same folder, then rename)."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from phantom_mmac._io import atomic_write, jsonable, provenance, write_json
from phantom_mmac.evaluate import conditions, figures
from phantom_mmac.evaluate.claims import (
    CONDITIONAL,
    METRIC_WORDS,
    NOT_REPRODUCED,
    REPRODUCED,
    SETTINGS_LEGEND,
    ClaimResult,
    compare_smaller,
)
from phantom_mmac.evaluate.metrics import METRICS, aggregate
from phantom_mmac.evaluate.oscillation import OSCILLATION_CUTOFF
from phantom_mmac.evaluate.render import FigureJob, rendering
from phantom_mmac.evaluate.runner import RunResult
from phantom_mmac.evaluate.scenarios import (
    FRICTION_STEP_FACTOR,
    FRICTION_STEP_TIME,
    OBSERVER_EPSILON,
    PAYLOAD_STEP_TIME,
    Scenario,
)
from phantom_mmac.evaluate.statistics import change_text, compared_words, interval_text

SCHEMA_VERSION = 1
SCHEMA_PATH = Path(__file__).with_name("summary.schema.json")
FIGURE_PAIRS = {
    "paper_state_feedback": ("cac", "mm_instant", "CAC (solid) and Theorem 2 (dashed)"),
    "paper_output_feedback": ("cac_ofb", "mm_instant_ofb", "CAOFB (solid) and Theorem 3 (dashed)"),
}
OSCILLATION_FIGURE = "paper_output_feedback"  # Fig. 5's scenario: claim 4, joint oscillation
TABLE_COLUMNS = (
    ("rms_error_norm", "RMS ‖e‖ [rad]", False),
    ("rms_error_transient", "RMS e, 1st period, max joint [rad]", True),
    ("peak_error_transient", "peak e, 1st period, max joint [rad]", True),
    ("effort", "∫‖τ‖²dt [N²m²s]", False),
    ("effort_beyond_gravity", "∫‖τ−G‖²dt", False),
    ("peak_torque", "peak τ, max joint [N m]", True),
    ("energy_copper_loss", "copper loss [J]", False),
    ("joint_oscillation", f"e above {OSCILLATION_CUTOFF:g} Hz, max joint [rad]", True),
    ("torque_variation", "TV(τ)/s, max joint [N m/s]", True),
    ("saturation_fraction", "saturated, max joint", True),
    ("switch_count", "switches", False),
    ("diverged", "diverged", False),
)


def _mean_scalar(values: np.ndarray, per_joint_max: bool) -> float:
    v = np.asarray(values, dtype=float)
    if v.ndim == 2 and per_joint_max:
        v = v.max(axis=1)
    with np.errstate(all="ignore"):
        return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")


def build_summary(
    scenarios: Sequence[Scenario],
    results: Sequence[RunResult],
    claims: Sequence[ClaimResult],
    config: Mapping[str, Any],
) -> dict[str, Any]:
    """The ``summary.json`` document (see ``summary.schema.json``)."""
    by_name = {s.name: s for s in scenarios}
    doc: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "versions": provenance(),
        "config": dict(config),
        "metrics": {
            k: {"per_joint": pj, "unit": u, "description": d} for k, (pj, u, d) in METRICS.items()
        },
        "scenarios": {},
        "claims": [c.as_dict() for c in claims],
    }
    for r in results:
        sc = by_name[r.scenario]
        entry = doc["scenarios"].setdefault(
            r.scenario, {"description": sc.description, "seeds": r.seeds, "runs": {}}
        )
        run = next(x for x in sc.runs if x.label == r.label)
        entry["runs"][r.label] = {
            **run.describe(),
            "n_episodes": len(r.seeds),
            "wall_time_s": r.wall_time,
            "termination_reasons": r.termination_reasons,
            "metrics": {k: aggregate(v) for k, v in r.metrics.items()},
        }
    return jsonable(doc)


def summary_csv(results: Sequence[RunResult]) -> str:
    """One row per (scenario, run, episode); per-joint metrics as three columns."""
    header = ["scenario", "run", "seed"]
    for name, (per_joint, _, _) in METRICS.items():
        header += [f"{name}_{j + 1}" for j in range(3)] if per_joint else [name]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(header)
    for r in results:
        for i, seed in enumerate(r.seeds):
            row: list[Any] = [r.scenario, r.label, seed]
            for name, (per_joint, _, _) in METRICS.items():
                v = np.asarray(r.metrics[name][i], dtype=float)
                row += [f"{x:.6g}" for x in np.atleast_1d(v)] if per_joint else [f"{float(v):.6g}"]
            writer.writerow(row)
    return buf.getvalue()


def scenario_table(results: Sequence[RunResult]) -> str:
    """Markdown table of the mean metrics of each run of one scenario."""
    head = "| run | " + " | ".join(c[1] for c in TABLE_COLUMNS) + " | wall [s] |"
    sep = "|" + "---|" * (len(TABLE_COLUMNS) + 2)
    lines = [head, sep]
    for r in results:
        cells = [f"{_mean_scalar(r.metrics[m], pj):.4g}" for m, _, pj in TABLE_COLUMNS]
        lines.append(f"| {r.label} | " + " | ".join(cells) + f" | {r.wall_time:.1f} |")
    return "\n".join(lines)


def claims_table(claims: Sequence[ClaimResult]) -> str:
    """Markdown table of the verdicts: per claim the numbers of every setting it was measured
    in (the paper's marked), the verdict and the conditions under which it holds."""
    lines = [
        "| # | claim of the paper | measured, per setting | verdict |",
        "|---|---|---|---|",
    ]
    for c in claims:
        verdict = f"**{c.verdict}**" + (f": {c.conditions}" if c.conditions else "")
        if c.old_rule_verdict != c.verdict:
            verdict += f" (old rule: {c.old_rule_verdict})"
        lines.append(f"| {c.number} | {c.claim} | {_measured_text(c)} | {verdict} |")
    return "\n".join(lines) + f"\n\n{SETTINGS_LEGEND}"


def _measured_text(c: ClaimResult) -> str:
    """The numbers of one claim as a table cell: settings separated by line breaks."""
    if not c.measured:
        return f"— (setting: {c.setting})" if c.setting else "—"
    parts = []
    for key, value in c.measured.items():
        if isinstance(value, Mapping) and "metrics" in value:
            parts.append(_setting_text(value))
        elif isinstance(value, Mapping):
            nums = ", ".join(
                f"{METRIC_WORDS.get(k, k)} {_number(v)}{_unit(k)}" for k, v in value.items()
            )
            parts.append(f"{key}: {nums}")
        else:
            parts.append(f"{key}: {_number(value)}")
    if "metrics" not in next(iter(c.measured.values()), {}) and c.setting:
        parts.insert(0, f"*{c.setting}* (the paper's setting)")
    return "<br>".join(parts)


def _unit(metric: str) -> str:
    return f" {METRICS[metric][1]}" if metric in METRICS else ""


def _number(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _change(m: Mapping[str, Any], n_seeds: int, with_p: bool = True) -> str:
    """A's mean relative difference to B, with its interval (and p-value) when there are
    several seeds: ``36 % lower`` or ``36 % lower [40 % lower to 31 % lower], p = 2e-09``."""
    text = change_text(m["relative_difference"])
    if n_seeds > 1:
        text += " " + interval_text(m["ci_low"], m["ci_high"])
        if with_p:
            p = m["p_value"]
            text += ", p = " + (f"{p:.2g}" if p is not None and np.isfinite(p) else "n/a")
    return text


def _setting_text(entry: Mapping[str, Any]) -> str:
    """``setting: metric a vs b unit (change [interval], p, seeds)`` for each metric of one
    setting; metrics outside the rule after "also:"."""
    paper = " (the paper's setting)" if entry["paper_setting"] else ""
    a, b = entry["a"], entry["b"]
    items = []
    for metric, m in entry["metrics"].items():
        unit = METRICS[metric][1] if metric in METRICS else ""
        n = m["n_seeds"]
        seeds = round(m["fraction_of_seeds"] * n)
        text = (
            f"{'' if m['in_rule'] else 'also: '}{METRIC_WORDS.get(metric, metric)} "
            f"{_number(m[a])} vs {_number(m[b])} {unit} ({_change(m, n)}, {seeds}/{n} seeds"
        )
        if "converged" in m:
            got = m["converged"]
            text += f"; reached in {got[a]} vs {got[b]}"
        text += ")"
        worse = m.get("joints_worse") or m.get("joints_worse_beyond_ci")
        if worse or (m.get("joints_better") and _mixed_joints(m)):
            per = ", ".join(
                f"j{j} {_change(pj, n, with_p=False)}" for j, pj in enumerate(m["per_joint"], 1)
            )
            text += f" [per joint: {per}]"
        items.append(text)
    window = f", {entry['window']}" if entry.get("window") else ""
    return f"*{entry['setting']}{window}*{paper}, {a} vs {b}: " + "; ".join(items)


def _mixed_joints(m: Mapping[str, Any]) -> bool:
    """Joints that moved in different directions (one better, another at all worse)."""
    return any(pj["relative_reduction"] < 0 for pj in m["per_joint"])


def _traces_of(results: Sequence[RunResult], scenario: str, labels: Sequence[str]) -> dict:
    found = {r.label: r.traces for r in results if r.scenario == scenario and r.traces}
    return {label: found[label] for label in labels if label in found}


def make_figures(results: Sequence[RunResult]) -> dict[str, bytes]:
    """All figures that the results allow, as PNG bytes by file name (drawn here)."""
    with rendering(figure_jobs(results), workers=1) as rendered:
        return rendered()


def figure_jobs(results: Sequence[RunResult]) -> list[FigureJob]:
    """The figures that the results allow, as jobs for :func:`~.render.rendering`."""
    out: list[FigureJob] = []
    for scenario, (a, b, title) in FIGURE_PAIRS.items():
        pair = _traces_of(results, scenario, (a, b))
        if len(pair) == 2:
            out.append((f"tracking_{scenario}.png", figures.tracking_figure, (pair, title)))
            out.append((f"parameters_{scenario}.png", figures.parameter_figure, (pair, title)))
            if scenario == OSCILLATION_FIGURE:
                heading = f"Joint oscillation (claim 4): {title}"
                out.append((f"oscillation_{scenario}.png", figures.oscillation_figure,
                            (pair, heading)))  # fmt: skip
    eps_runs = [r for r in results if r.scenario == "observer_epsilon"]
    if eps_runs:
        from phantom_mmac.evaluate.claims import is_unstable

        study = {run.label: run for run in OBSERVER_EPSILON.runs}
        points: dict[str, list[tuple[float, float, bool]]] = {}
        for r in eps_runs:
            run = study.get(r.label)
            if run is None:  # a run the user added to the scenario, not part of the study
                continue
            disc, delay = run.overrides["discretization"], run.env_options["delay"]
            peak = float(np.nanmax(np.asarray(r.metrics["peak_error"]).max(axis=-1)))
            points.setdefault(f"{disc}, delay={delay}", []).append(
                (float(run.overrides["epsilon"]), peak, bool(is_unstable(r.metrics).any()))
            )
        if points:
            out.append(("observer_epsilon.png", figures.epsilon_figure, (points,)))
    payload = {r.label: r.traces for r in results if r.scenario == "payload_step" and r.traces}
    if payload:
        out.append(("payload_step.png", figures.payload_figure, (payload, PAYLOAD_STEP_TIME)))
    friction = {r.label: r.traces for r in results if r.scenario == "friction_step" and r.traces}
    if friction:
        what = f"friction x{FRICTION_STEP_FACTOR:g}"
        heading = "Sudden friction change (outside the model)"
        out.append(("friction_step.png", figures.payload_figure,
                    (friction, FRICTION_STEP_TIME, what, heading)))  # fmt: skip
    mc = [r for r in results if r.scenario == "randomized"]
    if mc:
        values = {
            m: {
                r.label: np.asarray(r.metrics[m], dtype=float).reshape(len(r.seeds), -1).max(1)
                for r in mc
            }
            for m in ("rms_error_norm", "peak_error_transient", "effort")
        }
        values = {f"{METRICS[m][2]} [{METRICS[m][1]}]": v for m, v in values.items()}
        title = f"Monte Carlo over {len(mc[0].seeds)} randomized plants (paired seeds)"
        out.append(("randomized.png", figures.distribution_figure, (values, title)))
    rows = conditions.rows_of(results)
    if rows:
        out.append(("conditions_map.png", conditions.map_figure, (rows,)))
    return out


COMPARED_WITH_AGENTS = (
    "cac",
    "cac_ofb",
    "mm_instant",
    "mm_instant_ofb",
    "mm_robust",
    "mm_robust_ofb",
)
# compare_smaller's verdicts, said of an agent: better on every plant and by > 5 % on average
AGENT_VERDICT_WORDS = {REPRODUCED: "yes", CONDITIONAL: "partly", NOT_REPRODUCED: "no"}
BASELINE_FOR_AGENTS = "mm_instant"  # Algorithm 2: an agent without a named base is held to it
# an agent that learned the torques from scratch (zoo:FOLDER) builds on nothing: it is held to
# the simplest controller, the adaptive one and Algorithm 2
FROM_SCRATCH_REFERENCES = ("pd", "cac", "mm_instant")


def agent_base(model_path: str) -> str:
    """The fixed controller an agent builds on (its metadata's base or controller): the
    Algorithm 2 variant the agent has to beat."""
    from phantom_mmac.train.agents import read_metadata

    meta = read_metadata(model_path)
    return str(meta.get("base") or meta.get("controller") or BASELINE_FOR_AGENTS)


def learned_comparison(scenarios: Sequence[Scenario], results: Sequence[RunResult]) -> dict:
    """Learned agents against Algorithm 2 on the held-out randomized plants (paired seeds):
    per run RMS ‖e‖, peak error, effort; per agent the paired verdict against the Algorithm 2
    controller it runs on (its base, from its metadata); an agent learned from scratch (no
    base) against each of :data:`FROM_SCRATCH_REFERENCES` (``from_scratch``)."""
    learned = {
        r.label: None if r.policy == "zoo" else agent_base(r.model_path)
        for sc in scenarios
        if sc.name == "randomized"
        for r in sc.runs
        if r.model_path is not None
    }
    runs = {r.label: r for r in results if r.scenario == "randomized"}
    if not learned or BASELINE_FOR_AGENTS not in runs:
        return {}
    rows = {}
    references = ("pd",) if None in learned.values() else ()
    for label in (*references, *COMPARED_WITH_AGENTS, *sorted(learned)):
        if label not in runs:
            continue
        m = runs[label].metrics
        rms, peak = np.asarray(m["rms_error_norm"]), np.asarray(m["peak_error"]).max(axis=1)
        rows[label] = {
            "rms_error_norm_mean": float(np.nanmean(rms)),
            "rms_error_norm_std": float(np.nanstd(rms)),
            "peak_error_mean": float(np.nanmean(peak)),
            "effort_mean": float(np.nanmean(m["effort"])),
            "diverged": int(np.nansum(m["diverged"])),
        }
    def against(label: str, base: str) -> dict[str, Any]:
        verdict, numbers = compare_smaller(
            runs[label].metrics["rms_error_norm"], runs[base].metrics["rms_error_norm"]
        )
        return {"against": base, "beats_it": AGENT_VERDICT_WORDS[verdict], **numbers}

    verdicts, from_scratch = {}, {}
    for label in sorted(set(learned) & set(runs)):
        base = learned[label]
        if base is None:
            from_scratch[label] = {
                ref: against(label, ref) for ref in FROM_SCRATCH_REFERENCES if ref in runs
            }
        else:
            verdicts[label] = against(label, base if base in runs else BASELINE_FOR_AGENTS)
    return {
        "n_plants": len(runs[BASELINE_FOR_AGENTS].seeds),
        "seeds": runs[BASELINE_FOR_AGENTS].seeds,
        "runs": rows,
        "against_base": verdicts,
        "from_scratch": from_scratch,
    }


RMS_MEAN = "mean RMS ‖e‖"


def learned_markdown(comparison: Mapping[str, Any]) -> str:
    if not comparison:
        return ""
    lines = [
        f"\n## Learned agents against Algorithm 2\n\nHeld-out randomized plants "
        f"({comparison['n_plants']}, seeds {comparison['seeds'][0]}…{comparison['seeds'][-1]}, "
        "never used in training), paired across policies.\n",
        "| run | RMS ‖e‖ [rad] (mean ± std) | peak error, max joint [rad] | ∫‖τ‖²dt | diverged |",
        "|---|---|---|---|---|",
    ]
    for label, row in comparison["runs"].items():
        lines.append(
            f"| {label} | {row['rms_error_norm_mean']:.4g} ± {row['rms_error_norm_std']:.2g} | "
            f"{row['peak_error_mean']:.4g} | {row['effort_mean']:.4g} | {row['diverged']} |"
        )
    lines.append("")
    for label, v in comparison["against_base"].items():
        lines.append(
            f"- Does **{label}** beat the Algorithm 2 controller it runs on ({v['against']}) "
            f"in RMS ‖e‖? **{v['beats_it']}** — "
            f"{compared_words(label, v['against'], RMS_MEAN, -v['relative_reduction'], 1)}, "
            f"better on {v['fraction_of_seeds'] * 100:.0f} % of the plants."
        )
    for label, refs in comparison.get("from_scratch", {}).items():
        verdicts = "; ".join(
            f"{ref}: **{v['beats_it']}** "
            f"({compared_words(label, ref, RMS_MEAN, -v['relative_reduction'])}, "
            f"better on {v['fraction_of_seeds'] * 100:.0f} % of the plants)"
            for ref, v in refs.items()
        )
        lines.append(
            f"- **{label}** learned the torques from scratch (no base controller). Does it beat "
            f"the controllers in RMS ‖e‖? {verdicts}."
        )
    if any(row["diverged"] for row in comparison["runs"].values()):
        lines.append(
            "\nThe RMS ‖e‖ of a diverged episode is over its samples before the divergence."
        )
    return "\n".join(lines)


def learning_curve_jobs(scenarios: Sequence[Scenario]) -> list[FigureJob]:
    """One learning-curve figure per learned agent that has a training record (jobs for
    :func:`~.render.rendering`)."""
    from phantom_mmac.pretrained import training_record

    out: list[FigureJob] = []
    models = {r.label: r.model_path for sc in scenarios for r in sc.runs if r.model_path}
    for label, path in sorted(models.items()):
        record = training_record(path)
        if record and record.get("learning_curve"):
            title = f"{label}: {record.get('command', '')}"
            out.append((f"learning_curve_{label}.png", figures.learning_curve_figure,
                        (record["learning_curve"], title)))  # fmt: skip
    return out


def report_markdown(
    scenarios: Sequence[Scenario],
    results: Sequence[RunResult],
    claims: Sequence[ClaimResult],
    figure_names: Sequence[str],
    header: str,
    comparison: Mapping[str, Any] | None = None,
) -> str:
    parts = [
        f"# phantom_mmac evaluation\n\n{header}\n",
        "## The paper's claims\n",
        claims_table(claims),
        "\nVerdict rules:\n",
    ]
    parts += [f"- ({c.number}) {c.rule}" for c in claims]
    parts.append(learned_markdown(comparison or {}))
    parts.append(conditions.map_markdown(conditions.rows_of(results)))
    parts += [f"\n![{n}](figures/{n})" for n in figure_names if n == "conditions_map.png"]
    parts += [f"\n![{n}](figures/{n})" for n in figure_names if n.startswith("learning_curve")]
    for sc in scenarios:
        rs = [r for r in results if r.scenario == sc.name]
        if not rs:
            continue
        parts.append(
            f"\n## {sc.name}\n\n{sc.description}\n\nSeeds: {rs[0].seeds[:10]}"
            f"{' …' if len(rs[0].seeds) > 10 else ''} ({len(rs[0].seeds)} episodes, "
            f"means over episodes).\n"
        )
        parts.append(scenario_table(rs))
        for name in figure_names:
            if sc.name in name or (sc.name == "observer_epsilon" and name.startswith("observer")):
                parts.append(f"\n![{name}](figures/{name})")
    return "\n".join(parts) + "\n"


def write_run_folder(
    out_dir: Path,
    scenarios: Sequence[Scenario],
    results: Sequence[RunResult],
    claims: Sequence[ClaimResult],
    config: Mapping[str, Any],
    header: str,
    workers: int = 1,
) -> dict[str, Any]:
    """Write every output file into ``out_dir``; returns the summary document. The figures
    are drawn on ``workers`` processes while the other files are written."""
    out_dir = Path(out_dir)
    jobs = figure_jobs(results) + learning_curve_jobs(scenarios)
    with rendering(jobs, workers) as rendered:
        summary = _write_data(out_dir, scenarios, results, claims, config)
        figs = rendered()
    for name, png in figs.items():
        atomic_write(out_dir / "figures" / name, png)
    comparison = summary.get("learned_comparison", {})
    markdown = report_markdown(scenarios, results, claims, list(figs), header, comparison)
    atomic_write(out_dir / "report.md", markdown)
    return summary


def _write_data(
    out_dir: Path,
    scenarios: Sequence[Scenario],
    results: Sequence[RunResult],
    claims: Sequence[ClaimResult],
    config: Mapping[str, Any],
) -> dict[str, Any]:
    """config.json, summary.json, summary.csv and the traces; returns the summary."""
    summary = build_summary(scenarios, results, claims, config)
    comparison = learned_comparison(scenarios, results)
    if comparison:
        summary["learned_comparison"] = comparison
    rows = conditions.rows_of(results)
    if rows:
        summary["conditions_map"] = conditions.map_json(rows)
    write_json(out_dir / "config.json", summary["config"])
    write_json(out_dir / "summary.json", summary, indent=1)
    atomic_write(out_dir / "summary.csv", summary_csv(results))
    for r in results:
        if r.traces:
            buf = io.BytesIO()
            np.savez_compressed(buf, **r.traces)
            safe = "".join(ch if ch.isalnum() or ch in "-_=." else "_" for ch in r.label)
            atomic_write(out_dir / "traces" / f"{r.scenario}__{safe}.npz", buf.getvalue())
    return summary


# ---------------------------------------------------------------- what evaluate prints

# The results table of the terminal: the runs of the paper's experiment (section 3, the nominal
# plant), when they were played, else of every scenario played.
SUMMARY_SCENARIOS = ("paper_state_feedback", "paper_output_feedback")
SUMMARY_COLUMNS = ("rms_error_norm", "peak_error_transient", "effort", "switch_count")


def claim_line(c: ClaimResult) -> str:
    """One claim in one line: its number, verdict and words, and what was measured in the
    paper's setting (the first setting run, if that one was not), each metric's change worded
    by :func:`~phantom_mmac.evaluate.statistics.compared_words`."""
    head = f"{c.number:>2}  {c.verdict}: {c.claim}"
    if not c.measured:
        return f"{head} (its scenarios were not run)"
    entries = list(c.measured.values())
    if isinstance(entries[0], Mapping) and "metrics" in entries[0]:  # "a smaller than b"
        entry = next((e for e in entries if e["paper_setting"]), entries[0])
        where = "the paper's setting" if entry["paper_setting"] else entry["setting"]
        said = "; ".join(
            compared_words(
                entry["a"], entry["b"], METRIC_WORDS.get(m, m), -numbers["relative_reduction"]
            )
            for m, numbers in entry["metrics"].items()
        )
        return f"{head}. In {where}: {said}"
    if c.conditions:
        return f"{head}. {c.conditions}"
    key, values = next(iter(c.measured.items()))
    if isinstance(values, Mapping):
        values = ", ".join(
            f"{METRIC_WORDS.get(k, k)} {_number(v)}{_unit(k)}" for k, v in values.items()
        )
    return f"{head}. {key}: {values}"


def results_table(results: Sequence[RunResult]) -> str:
    """Plain-text table of the mean metrics of :data:`SUMMARY_COLUMNS`, one row per run of
    the :data:`SUMMARY_SCENARIOS` played (of every scenario if none was), with a scenario
    column when the rows come from more than one scenario."""
    rows = [r for r in results if r.scenario in SUMMARY_SCENARIOS] or list(results)
    columns = {name: (title, per_joint) for name, title, per_joint in TABLE_COLUMNS}
    several = len({r.scenario for r in rows}) > 1
    head = (["scenario"] if several else []) + ["run"] + [columns[m][0] for m in SUMMARY_COLUMNS]
    body = []
    for r in rows:
        cells = [f"{_mean_scalar(r.metrics[m], columns[m][1]):.4g}" for m in SUMMARY_COLUMNS]
        body.append(([r.scenario] if several else []) + [r.label] + cells)
    widths = [max(len(row[i]) for row in [head, *body]) for i in range(len(head))]
    lines = [head, ["-" * w for w in widths], *body]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in lines
    )


def terminal_summary(claims: Sequence[ClaimResult], results: Sequence[RunResult],
                     out_dir: Path) -> str:
    """What ``evaluate`` prints at the end: a line per claim, the results table, the run
    folder. The claims' numbers in every setting and a table per scenario are in the run
    folder's report.md (and on the screen with ``--verbose``: :func:`full_tables`)."""
    scenarios = sorted({r.scenario for r in results} & set(SUMMARY_SCENARIOS)) or sorted(
        {r.scenario for r in results}
    )
    parts = [
        "The paper's claims (the rules, and the numbers of every setting: report.md)",
        *(claim_line(c) for c in claims),
        "",
        f"Results: means over the episodes of {', '.join(scenarios)} (every scenario: report.md)",
        results_table(results),
        "",
        f"wrote {out_dir}",
    ]
    return "\n".join(parts)


def full_tables(out_dir: Path) -> str:
    """The full tables of the run folder's report.md, as ``--verbose`` prints them: the file's
    text without its figure lines (the figures are files in ``figures/``)."""
    text = (Path(out_dir) / "report.md").read_text()
    return "\n".join(ln for ln in text.splitlines() if not ln.startswith("!["))
