"""Study files (``phantom-mmac evaluate --study FILE.yaml``): the shipped files are the built-in
scenarios, a scenario survives the trip to a file and back, every kind of bad study is exit 2
with one line naming the key's path before any episode, and a study plays the numbers of the
built-in scenario it writes down."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import byo_plugins
import pytest
import yaml

import phantom_mmac.cli as top_cli
from phantom_mmac.envs.dynamics import NOMINAL_THETA
from phantom_mmac.envs.episode import RESET_OPTION_KEYS
from phantom_mmac.evaluate import cli, compare
from phantom_mmac.evaluate import policy_sources as ps
from phantom_mmac.evaluate.metrics import aggregate
from phantom_mmac.evaluate.scenarios import SCENARIOS, PolicyRun, Scenario, parse_policies
from phantom_mmac.evaluate.study import (
    BUILTIN_FILES,
    SCENARIO_KEYS,
    StudyError,
    dump_study,
    load_study,
    parse_study,
    scenario_dict,
    write_builtin_studies,
)
from phantom_mmac.policies.registry import ACCEPTED_OVERRIDES

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples" / "studies"


# ------------------------------------------------------------------ the shipped files


@pytest.mark.parametrize("stem", list(BUILTIN_FILES))
def test_each_shipped_file_reads_as_the_builtin_scenarios(stem):
    assert load_study(EXAMPLES / f"{stem}.yaml") == [SCENARIOS[n] for n in BUILTIN_FILES[stem]]


def test_the_shipped_files_hold_every_builtin_scenario_once():
    held = [name for names in BUILTIN_FILES.values() for name in names]
    assert sorted(held) == sorted(SCENARIOS)
    assert BUILTIN_FILES["conditions_map"] == (
        "conditions_map_nominal",
        "conditions_map_randomized",
    )


def test_the_shipped_files_are_what_the_generator_writes(tmp_path):
    """``python -m phantom_mmac.evaluate.study examples/studies`` regenerates them: after a
    change to a built-in scenario this test fails until the files are rewritten."""
    written = write_builtin_studies(tmp_path)
    assert sorted(p.name for p in written) == sorted(p.name for p in EXAMPLES.glob("*.yaml"))
    for path in written:
        assert path.read_bytes() == (EXAMPLES / path.name).read_bytes(), path.name
        assert path.read_text().startswith("# The built-in scenario")


def test_the_keys_are_the_scenario_fields():
    assert sorted(SCENARIO_KEYS) == sorted(f.name for f in dataclasses.fields(Scenario))


# ------------------------------------------------------------------ to a file and back


def test_a_minimal_study_takes_the_scenario_defaults():
    (sc,) = parse_study({"scenarios": [{"name": "s", "runs": [{"policy": "cac"}]}]})
    assert sc == Scenario("s", "", (PolicyRun("cac", "cac"),))
    assert (sc.env_id, sc.duration, sc.n_seeds, sc.seed_base) == ("PhantomTracking-v1", 24.0, 1, 0)


def test_every_key_survives_the_trip_to_yaml_and_back(tmp_path):
    model = tmp_path / "agent.zip"
    model.write_bytes(b"")  # the loader checks the path; evaluate checks the agent's content
    sc = Scenario(
        name="all_keys",
        description="every key away from its default",
        env_id="PhantomTrackingRandomized-v1",
        env_kwargs={"encoder_noise": 1e-5, "tau_max": [0.3, 0.3, 0.3]},
        reset_options={"payload_schedule": [(2.0, 0.01), (3.0, 0.02)]},
        duration=4.5,
        n_seeds=3,
        seed_base=123,
        period=4.0,
        event_time=2.0,
        keep_traces=2,
        runs=(
            PolicyRun("cac Γ/10", "cac", {"gamma": 0.1 / 3, "kp": [1.0, 2.0, 3.0]}, {"delay": 1}),
            PolicyRun(
                "ct", "computed_torque", {"theta": tuple(1.5 * float(v) for v in NOMINAL_THETA)}
            ),
            PolicyRun(
                "agent", "residual", env_options={"encoder_noise": 0.0}, model_path=str(model)
            ),
        ),
    )
    d = scenario_dict(sc)
    assert list(d) == list(SCENARIO_KEYS)
    assert d["runs"][2] == {
        "label": "agent",
        "policy": f"residual:{model}",
        "env_options": {"encoder_noise": 0.0},
    }
    text = dump_study([sc], "a header\nof two lines")
    assert text.startswith("# a header\n# of two lines\n\nscenarios:\n")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    assert load_study(path) == [sc]
    assert yaml.safe_load(text) == {"scenarios": [json.loads(json.dumps(d))]}


def test_the_example_of_the_docs_reads_as_it_says(tmp_path, monkeypatch):
    """docs/studies.md's example (run from the repository, where its agent path points)."""
    docs = (REPO / "docs" / "studies.md").read_text()
    example = docs.split("```yaml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "example.yaml"
    path.write_text(example)
    monkeypatch.chdir(REPO)
    (sc,) = load_study(path)
    assert (sc.name, sc.env_id, sc.duration, sc.n_seeds, sc.seed_base, sc.event_time) == (
        "payload_30g",
        "PhantomTrackingRandomized-v1",
        16.0,
        4,
        30000,
        8.0,
    )
    assert sc.seeds() == [30000, 30001, 30002, 30003]
    assert sc.reset_options == {"payload_schedule": ((8.0, 0.03),)}
    assert sc.runs[2] == PolicyRun("mm_instant forgetting=1/s", "mm_instant", {"forgetting": 1.0})
    assert sc.runs[3].env_options == {"delay": 1} and sc.runs[3].overrides == {}
    agent = sc.runs[4]
    assert (agent.policy, agent.model_path) == (
        "residual",
        "phantom_mmac/pretrained/residual_sac.zip",
    )


def test_a_learned_agent_gets_the_label_the_command_line_gives_it(tmp_path):
    model = tmp_path / "best.zip"
    model.write_bytes(b"")
    (sc,) = parse_study({"scenarios": [{"name": "s", "runs": [{"policy": f"switching:{model}"}]}]})
    (from_cli,) = parse_policies([f"switching:{model}"])
    assert sc.runs == (from_cli,) and from_cli.label == "switching:best"


# ------------------------------------------------------------------ policies from anywhere


@pytest.fixture(scope="module")
def sb3_zips(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    return byo_plugins.untrained_sb3_zips(tmp_path_factory.mktemp("sb3"))


def test_factory_and_sb3_runs_are_policy_sources_and_survive_the_trip(sb3_zips):
    runs = [
        {"factory": "byo_plugins:stiff_spring"},
        {"label": "net", "sb3": f"ppo:{sb3_zips['torque']}", "env_options": {"delay": 1}},
    ]
    (sc,) = parse_study({"scenarios": [{"name": "s", "runs": runs}]})
    factory, net = sc.runs
    assert factory == ps.resolve("byo_plugins:stiff_spring").run("byo_plugins:stiff_spring")
    assert factory.factory.kind == ps.IMPORTED and factory.label == "byo_plugins:stiff_spring"
    spec = f"sb3:ppo:{sb3_zips['torque']}"
    assert (net.label, net.policy, net.factory) == ("net", spec, ps.resolve(spec))
    assert net.env_options == {"delay": 1}
    assert scenario_dict(sc)["runs"] == [
        {"label": "byo_plugins:stiff_spring", "factory": "byo_plugins:stiff_spring"},
        {"label": "net", "sb3": f"ppo:{sb3_zips['torque']}", "env_options": {"delay": 1}},
    ]
    assert parse_study({"scenarios": [scenario_dict(sc)]}) == [sc]


def test_an_sb3_zip_of_other_spaces_is_refused_at_its_key(sb3_zips):
    run = {"sb3": f"ppo:{sb3_zips['pendulum']}"}
    with pytest.raises(StudyError) as caught:
        parse_study({"scenarios": [{"name": "s", "runs": [run]}]})
    message = str(caught.value)
    assert message.startswith("the study: scenarios[0].runs[0].sb3: its observation space Box(")
    assert "does not match the env's Box(" in message and "\n" not in message


def test_a_learned_agent_under_factory_is_sent_to_policy(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a relative path: the form factory's pattern lets through
    (tmp_path / "agent.zip").write_bytes(b"")
    with pytest.raises(StudyError) as caught:
        parse_study({"scenarios": [{"name": "s", "runs": [{"factory": "residual:agent.zip"}]}]})
    assert str(caught.value) == (
        "the study: scenarios[0].runs[0].factory: expected module:callable (a policy object or "
        "a zero-argument factory), got 'residual:agent.zip'; a built-in name or learned agent "
        "goes under policy"
    )


def test_a_study_of_factory_and_sb3_runs_plays_compares_numbers(sb3_zips, tmp_path):
    study = {
        "scenarios": [
            {
                "name": "plugins",
                "duration": 0.25,
                "n_seeds": 2,
                "seed_base": 30000,
                "runs": [
                    {"policy": "pd"},
                    {"label": "stiff", "factory": "byo_plugins:stiff_spring"},
                    {"label": "net", "sb3": f"ppo:{sb3_zips['torque']}"},
                ],
            }
        ]
    }
    path = tmp_path / "plugins.yaml"
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "out"
    argv = ["evaluate", "--study", str(path), "--workers", "1", "--quiet", "--out", str(out)]
    assert top_cli.main(argv) == 0
    (folder,) = out.iterdir()
    runs = json.loads((folder / "summary.json").read_text())["scenarios"]["plugins"]["runs"]
    (sc,) = parse_study(study)
    want = compare(
        {"pd": "pd", "stiff": byo_plugins.stiff_spring, "net": f"sb3:ppo:{sb3_zips['torque']}"},
        sc,
    )
    assert want.seeds == [30000, 30001]
    for label in ("pd", "stiff", "net"):
        for metric in ("rms_error_norm", "effort", "peak_error"):
            expected = aggregate(want.result(label).metrics[metric])
            assert runs[label]["metrics"][metric] == json.loads(json.dumps(expected)), label


# ------------------------------------------------------------------ bad studies: exit 2


def _study(*runs: str, scenario: str = "") -> str:
    body = "".join(f"      - {r}\n" for r in runs)
    return f"scenarios:\n  - name: s\n{scenario}    runs:\n{body}"


GOOD_RUNS = ("{policy: cac}", "{policy: pd}")
BAD_STUDIES = {
    "missing file": (None, "cannot read study {path}: No such file or directory"),
    "YAML syntax": (
        "scenarios:\n  - name: s\n    runs: [{policy: cac\n",
        "study {path} is not valid YAML: expected ',' or '}}', but got '<stream end>' at line 4",
    ),
    "not a mapping": ("- name: s\n", "study {path} must be a mapping of keys, got list"),
    "unknown top key": (
        "scenario: []\n",
        "{path}: scenario: got []; Extra inputs are not permitted; accepted keys: scenarios",
    ),
    "no scenarios": (
        "scenarios: []\n",
        "{path}: scenarios: got []; List should have at least 1 item after validation, not 0",
    ),
    "unknown scenario key": (
        _study(*GOOD_RUNS, scenario="    seeds: 3\n"),
        "{path}: scenarios[0].seeds: got 3; Extra inputs are not permitted; accepted keys: name, "
        "description, env_id, ",
    ),
    "unknown run key": (
        _study(*GOOD_RUNS, "{policy: cac, label: x, override: {gamma: 1.0}}"),
        "{path}: scenarios[0].runs[2].override: got {{'gamma': 1.0}}; Extra inputs are not "
        "permitted; accepted keys: label, policy, factory, sb3, overrides, env_options",
    ),
    "bad override value": (
        _study(*GOOD_RUNS, "{policy: cac, label: x, overrides: {gamma: -1.0}}"),
        "{path}: scenarios[0].runs[2].overrides.gamma: gamma must be positive definite, got ",
    ),
    "bad override type": (
        _study(
            *GOOD_RUNS,
            "{policy: mm_instant, overrides: {gate: identified, excitation_threshold: 3e-6}}",
        ),
        "{path}: scenarios[0].runs[2].overrides.excitation_threshold: excitation_threshold must "
        "be a real number, got '3e-6'",  # YAML 1.1: 3e-6 without a point is a string
    ),
    "override of another setting": (
        _study("{policy: mm_instant, overrides: {excitation_threshold: 3.0e-6}}"),
        "{path}: scenarios[0].runs[0].overrides.excitation_threshold: ['excitation_threshold'] "
        "apply only to gate='identified' (gate is 'wellposed')",
    ),
    "overflowing override": (
        _study("{policy: cac_ofb, overrides: {epsilon: 1.0e+308}}"),
        "{path}: scenarios[0].runs[0].overrides.epsilon: ",
    ),
    "unknown override": (
        _study("{policy: cac, overrides: {gama: 1.0}}"),
        "{path}: scenarios[0].runs[0].overrides.gama: unknown override for policy 'cac'; "
        "accepted: allow_unstable, discretization, epsilon, gamma, ",
    ),
    "unknown policy": (
        _study("{policy: cak}"),
        "{path}: scenarios[0].runs[0].policy: got 'cak'; Input should be 'pd', "
        "'computed_torque', 'cac', ",
    ),
    "unknown learned kind": (
        _study("{policy: 'resid:a.zip'}"),
        "{path}: scenarios[0].runs[0].policy: got 'resid:a.zip'; String should match pattern "
        "'^(residual|switching|zoo):.+$'",
    ),
    "agent file missing": (
        _study("{policy: 'residual:no/such.zip'}"),
        "{path}: scenarios[0].runs[0].policy: no model file no/such.zip",
    ),
    "computed torque without theta": (
        _study("{policy: computed_torque}"),
        "{path}: scenarios[0].runs[0].overrides: computed_torque needs theta=",
    ),
    "duplicate label": (
        _study(*GOOD_RUNS, "{policy: cac}"),
        "{path}: scenarios[0].runs[2].label: 'cac' is also runs[0]'s label",
    ),
    "bad run env option": (
        _study(*GOOD_RUNS, "{policy: pd, label: late, env_options: {delay: 99}}"),
        "{path}: scenarios[0].runs[2].env_options.delay: reset option 'delay' must be in [0, 8] "
        "samples, got 99",
    ),
    "bad reset option": (
        _study(*GOOD_RUNS, scenario="    reset_options: {payload_schedule: [[1.0, -0.1]]}\n"),
        "{path}: scenarios[0].reset_options.payload_schedule: reset option 'payload_schedule' "
        "values must be finite and >= 0",
    ),
    "unknown reset option": (
        _study(*GOOD_RUNS, scenario="    reset_options: {payloads: 0.1}\n"),
        "{path}: scenarios[0].reset_options.payloads: got 'payloads'; Input should be 'theta', ",
    ),
    "bad env kwarg": (
        _study(*GOOD_RUNS, scenario="    env_kwargs: {tau_max: [1.0, 2.0]}\n"),
        "{path}: scenarios[0].env_kwargs.tau_max: tau_max must be 3 finite numbers > 0, got ",
    ),
    "unknown env kwarg": (
        _study(*GOOD_RUNS, scenario="    env_kwargs: {tau: 1.0}\n"),
        "{path}: scenarios[0].env_kwargs.tau: got an unexpected keyword argument 'tau'; "
        "accepted: coulomb, ",
    ),
    "env kwarg evaluate sets": (
        _study(*GOOD_RUNS, scenario="    env_kwargs: {duration: 3.0}\n"),
        "{path}: scenarios[0].env_kwargs.duration: got 'duration'; evaluate sets duration: one "
        "env per seed, played once to the scenario's duration",
    ),
    "unknown env": (
        _study(*GOOD_RUNS, scenario="    env_id: CartPole-v1\n"),
        "{path}: scenarios[0].env_id: got 'CartPole-v1'; Input should be 'PhantomTracking-v1' "
        "or 'PhantomTrackingRandomized-v1'",
    ),
    "too many seeds": (
        _study(*GOOD_RUNS, scenario="    n_seeds: 10001\n"),
        "{path}: scenarios[0].n_seeds: got 10001; Input should be less than or equal to 10000",
    ),
    "duration below a step": (
        _study(*GOOD_RUNS, scenario="    duration: 0.001\n"),
        "{path}: scenarios[0].duration: must be >= one control period 0.005 s",
    ),
    "bad name": (
        "scenarios:\n  - {name: a/b, runs: [{policy: cac}]}\n",
        "{path}: scenarios[0].name: got 'a/b'; String should match pattern "
        "'^[A-Za-z0-9_][A-Za-z0-9_.-]*$'",
    ),
    "factory does not import": (
        _study("{factory: 'byo_no_such_module:Thing'}"),
        "{path}: scenarios[0].runs[0].factory: ModuleNotFoundError: No module named "
        "'byo_no_such_module'",
    ),
    "factory raises": (
        _study("{factory: 'byo_plugins:raising_factory'}"),
        "{path}: scenarios[0].runs[0].factory: OSError: no such device",
    ),
    "factory without predict": (
        _study("{factory: 'byo_plugins:no_predict'}"),
        "{path}: scenarios[0].runs[0].factory: built a object, which has no predict()",
    ),
    "factory a built-in name": (
        _study("{factory: pd}"),
        "{path}: scenarios[0].runs[0].factory: got 'pd'; String should match pattern "
        "'^[A-Za-z_][\\w.]*:[A-Za-z_][\\w.]*$'",
    ),
    "factory with overrides": (
        _study("{factory: 'byo_plugins:Spring', overrides: {gain: 2.0}}"),
        "{path}: scenarios[0].runs[0].overrides: a factory policy takes no overrides",
    ),
    "sb3 unknown algorithm": (
        _study("{sb3: 'a2c:x.zip'}"),
        "{path}: scenarios[0].runs[0].sb3: expected sb3:ALGO:PATH with ALGO one of ",
    ),
    "sb3 file missing": (
        _study("{sb3: 'ppo:no/such.zip'}"),
        "{path}: scenarios[0].runs[0].sb3: no model file no/such.zip",
    ),
    "two policies in a run": (
        _study("{policy: cac, factory: 'byo_plugins:Spring'}"),
        "{path}: scenarios[0].runs[0]: got {{'policy': 'cac', 'factory': 'byo_plugins:Spring'}}; "
        "needs exactly one of policy, factory, sb3; it has policy, factory\n",
    ),
    "no policy in a run": (
        _study("{label: x}"),
        "{path}: scenarios[0].runs[0]: got {{'label': 'x'}}; needs exactly one of policy, "
        "factory, sb3; it has none\n",
    ),
    "sb3 without an algorithm": (
        _study("{sb3: model.zip}"),
        "{path}: scenarios[0].runs[0].sb3: got 'model.zip'; String should match pattern "
        "'^[^:]+:.+$'",
    ),
    "duplicate scenario": (
        "scenarios:\n  - {name: a, runs: [{policy: cac}]}\n  - {name: a, runs: [{policy: pd}]}\n",
        "{path}: scenarios[1].name: 'a' is also scenarios[0]'s",
    ),
}


@pytest.mark.parametrize("kind", list(BAD_STUDIES))
def test_a_bad_study_is_exit_2_with_one_line_naming_the_key(tmp_path, capsys, kind):
    text, expected = BAD_STUDIES[kind]
    path = tmp_path / "study.yaml"
    if text is not None:
        path.write_text(text)
    out = tmp_path / "results"
    assert top_cli.main(["evaluate", "--study", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith("phantom-mmac evaluate: error: " + expected.format(path=path)), err
    assert not out.exists()  # refused before the run folder, so before any episode


def test_the_command_prints_one_line_when_a_value_overflows_in_the_checks(tmp_path):
    """In a process of its own (pytest would catch NumPy's warnings): only the error line."""
    path = tmp_path / "huge.yaml"
    path.write_text(_study("{policy: pd, env_options: {payload: 1.0e+308}}"))
    argv = [sys.executable, "-m", "phantom_mmac.cli", "evaluate", "--study", str(path)]
    done = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith(
        f"phantom-mmac evaluate: error: {path}: scenarios[0].runs[0].env_options.payload: "
        "plant theta must be finite, got [[ 1.491891e-003 "
    ), done.stderr
    assert done.stderr.count("\n") == 1, done.stderr


def test_scenario_picks_among_the_study_s_scenarios(tmp_path, capsys):
    path = tmp_path / "two.yaml"
    path.write_text(
        "scenarios:\n  - {name: a, runs: [{policy: cac}]}\n  - {name: b, runs: [{policy: pd}]}\n"
    )
    args = top_cli.build_parser().parse_args(["evaluate", "--study", str(path), "--scenario", "b"])
    assert [sc.name for sc in cli.select_scenarios(args)] == ["b"]
    args = top_cli.build_parser().parse_args(["evaluate", "--study", str(path), "--duration", "2"])
    assert [(sc.name, sc.duration) for sc in cli.select_scenarios(args)] == [("a", 2.0), ("b", 2.0)]
    assert top_cli.main(
        ["evaluate", "--study", str(path), "--scenario", "payload_step", "--quiet"]
    ) == 2
    assert capsys.readouterr().err == (
        f"phantom-mmac evaluate: error: --scenario payload_step: not in study {path}; its "
        "scenarios: a, b\n"
    )


def test_a_study_error_is_a_value_error_for_library_callers(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(_study("{policy: cac, overrides: {lambda0: 0}}"))
    at = r"s\.yaml: scenarios\[0\]\.runs\[0\]\.overrides\.lambda0: "
    with pytest.raises(StudyError, match=at + "lambda0 must "):
        load_study(path)
    assert issubclass(StudyError, ValueError)


# ------------------------------------------------------------------ end to end


def _run_folder(out: Path, *argv: str) -> Path:
    common = ["--policy", "cac", "--policy", "mm_instant", "--seeds", "3", "--duration", "0.5"]
    assert top_cli.main(
        ["evaluate", *argv, *common, "--workers", "1", "--quiet", "--out", str(out)]
    ) == 0
    (folder,) = out.iterdir()
    return folder


def _without_timings(summary: dict) -> dict:
    for sc in summary["scenarios"].values():
        for run in sc["runs"].values():
            del run["wall_time_s"]
    return {k: summary[k] for k in ("scenarios", "claims")} | {
        k: summary["config"][k] for k in ("scenarios", "seeds")
    }


def test_the_shipped_study_plays_the_numbers_of_the_builtin_scenario(tmp_path):
    """The Monte-Carlo scenario (its own env id and held-out seed block 10000...) played from
    its file and by name: the same rows to the byte and the same summary less the timings."""
    by_file = _run_folder(tmp_path / "file", "--study", str(EXAMPLES / "randomized.yaml"))
    by_name = _run_folder(tmp_path / "name", "--scenario", "randomized")
    csv_text = (by_file / "summary.csv").read_text()
    assert csv_text == (by_name / "summary.csv").read_text()
    rows = csv_text.splitlines()[1:]
    # cac, mm_instant and its gate=identified variant (--policy keeps a policy's variants)
    assert [r.split(",")[2] for r in rows] == ["10000", "10001", "10002"] * 3
    summaries = [json.loads((f / "summary.json").read_text()) for f in (by_file, by_name)]
    assert _without_timings(summaries[0]) == _without_timings(summaries[1])


# Values of the wrong type, sign, shape or size; 1e308 overflows what the checks compute.
GARBAGE = (None, True, "x", "3e-4", -1, 0, 1.5, 1e308, float("nan"), [], [1, 2], [[1, 2]], {})
NOMINAL = [float(v) for v in NOMINAL_THETA]
ENV_ARGS = (
    "dt",
    "tau_max",
    "viscous",
    "max_delay",
    "parameters",
    "reference",
    "payload",
    "randomize",
    "error_scale",
    "torque_weight",
    "encoder_resolution",
    "max_speed",
)


def _keyed_cases():
    """(path of the key, study) for every garbage value of every key of every layer."""

    def study(run=None, **scenario):
        return {"scenarios": [{"name": "s", "runs": [run or {"policy": "cac"}], **scenario}]}

    for value in GARBAGE:
        for key in SCENARIO_KEYS:
            yield f"scenarios[0].{key}", study(**{key: value})
        for key in ("label", "policy", "overrides", "env_options"):
            yield f"scenarios[0].runs[0].{key}", study({"policy": "cac", key: value})
        for key in ("factory", "sb3"):  # in place of policy
            yield f"scenarios[0].runs[0].{key}", study({key: value})
        for key in RESET_OPTION_KEYS:
            run = {"policy": "cac", "env_options": {key: value}}
            yield f"scenarios[0].runs[0].env_options.{key}", study(run)
        for key in ENV_ARGS:
            if key != "dt" or value != 1e308:  # a 1e308 s period is longer than the duration
                yield f"scenarios[0].env_kwargs.{key}", study(env_kwargs={key: value})
        for policy in ("mm_instant_ofb", "mm_prerouted", "mm_robust", "computed_torque"):
            for key in ACCEPTED_OVERRIDES[policy]:
                given = {"theta": NOMINAL} if policy == "computed_torque" else {}
                run = {"policy": policy, "overrides": {**given, key: value}}
                yield f"scenarios[0].runs[0].overrides.{key}", study(run)


def test_every_bad_value_of_every_key_is_one_line_at_its_path():
    """Garbage in every key the study, the env and the policies read: read or refused as a
    StudyError whose one line starts with that key's path; never another exception."""
    paths, refused = set(), set()
    for want, data in _keyed_cases():
        paths.add(want)
        try:
            parse_study(data)
        except StudyError as err:
            refused.add(want)
            assert "\n" not in str(err) and str(err).startswith(f"the study: {want}"), str(err)
    assert refused == paths  # every key refuses some of the garbage (the rest it accepts)
