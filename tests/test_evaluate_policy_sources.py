"""evaluate.policy_sources: specs resolved without importing, entry points of an installed
distribution, plain SB3 zips checked against the env's spaces, list_policies."""

from __future__ import annotations

import pickle
import sys

import byo_plugins
import numpy as np
import pytest

from phantom_mmac.evaluate import policy_sources as ps
from phantom_mmac.policies import POLICY_NAMES, ControllerPolicy

DIST = "byo-fake-plugins"


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """A distribution on sys.path with three entry points: a class, a broken module, and one
    that shadows a built-in name."""
    (tmp_path / "byo_ep_module.py").write_text(
        "from byo_plugins import Spring\n"
        "class Gentle(Spring):\n"
        '    """A gentle spring from an installed package."""\n'
        "    stateful = False\n"
    )
    info = tmp_path / f"{DIST.replace('-', '_')}-1.2.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {DIST}\nVersion: 1.2\n")
    (info / "entry_points.txt").write_text(
        f"[{ps.ENTRY_POINT_GROUP}]\n"
        "gentle = byo_ep_module:Gentle\n"
        "broken = byo_ep_missing_module:Thing\n"
        "pd = byo_ep_module:Gentle\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_specs_resolve_to_their_kind_without_importing_anything():
    sys.modules.pop("byo_plugins_never", None)
    assert ps.resolve("mm_instant").kind == ps.BUILT_IN
    source = ps.resolve("byo_plugins_never.sub:Some.attr")
    assert (source.kind, source.target) == (ps.IMPORTED, ("byo_plugins_never.sub", "Some.attr"))
    assert "byo_plugins_never" not in sys.modules
    with pytest.raises(ps.PolicySpecError, match="ModuleNotFoundError"):
        source()


def test_a_source_pickles_and_rebuilds_the_same_policy():
    source = ps.resolve("byo_plugins:stiff_spring")
    again = pickle.loads(pickle.dumps(source))
    assert again == source and again.picklable
    obs = np.random.default_rng(0).normal(size=(4, 12))
    np.testing.assert_array_equal(again().predict(obs)[0], source().predict(obs)[0])
    assert again().gain == 2.0


def test_a_built_in_builds_as_evaluate_plays_it():
    policy = ps.resolve("computed_torque")()
    assert isinstance(policy, ControllerPolicy) and policy.name == "computed_torque"
    run = ps.resolve("computed_torque").run("ct")
    assert (run.label, run.policy, run.factory) == ("ct", "computed_torque", None)
    assert "theta" in run.overrides


def test_entry_points_appear_by_name(installed):
    source = ps.resolve("gentle")
    assert source.kind == ps.ENTRY_POINT
    assert type(source()).__name__ == "Gentle"
    assert ps.resolve("pd").kind == ps.BUILT_IN  # a built-in wins over its namesake
    with pytest.raises(ps.PolicySpecError, match="^policy broken: ModuleNotFoundError"):
        ps.resolve("broken")()


def test_list_policies_names_everything_with_origin_and_state(installed):
    every = ps.list_policies()
    listed = {p.name: p for p in reversed(every)}  # a name listed twice: its first entry
    for name in POLICY_NAMES:
        assert listed[name].origin == ps.BUILT_IN and listed[name].stateful is True
        assert listed[name].description
    gentle = listed["gentle"]
    assert gentle.description == "A gentle spring from an installed package."
    assert gentle.origin == f"{ps.ENTRY_POINT} ({DIST} 1.2)" and gentle.stateful is False
    assert listed["broken"].description.startswith("cannot be loaded: ModuleNotFoundError")
    assert listed["broken"].stateful is None
    assert set(ps.SPEC_FORMS) <= set(listed)
    assert [p.name for p in ps.list_policies()].count("pd") == 2  # and the shadowed one says so
    assert any(p.name == "pd" and p.description.startswith("shadowed") for p in ps.list_policies())


@pytest.fixture(scope="module")
def sb3_zips(tmp_path_factory):
    """Untrained PPO models saved on the torque env and on another env's spaces."""
    pytest.importorskip("stable_baselines3")
    return byo_plugins.untrained_sb3_zips(tmp_path_factory.mktemp("sb3"))


def test_a_plain_sb3_zip_plays_as_its_model_predicts(sb3_zips):
    from stable_baselines3 import PPO

    source = ps.resolve(f"sb3:ppo:{sb3_zips['torque']}")
    policy = ps.checked_policy(source, "PhantomTracking-v1")
    obs = np.random.default_rng(1).normal(size=(5, 12))
    want, _ = PPO.load(sb3_zips["torque"], device="cpu").predict(obs, deterministic=True)
    got, state = policy.predict(obs, None, np.ones(5, dtype=bool), True)
    np.testing.assert_array_equal(got, want)
    assert got.shape == (5, 3) and state is None


def test_an_sb3_zip_of_other_spaces_is_refused_in_one_line(sb3_zips):
    spec = f"sb3:ppo:{sb3_zips['pendulum']}"
    with pytest.raises(ps.PolicySpecError) as caught:
        ps.checked_policy(ps.resolve(spec), "PhantomTracking-v1")
    message = str(caught.value)
    assert message.startswith(f"policy {spec}: its observation space Box(")
    assert "(3,)" in message and "(12,)" in message and "\n" not in message


def test_an_sb3_algorithm_is_named_in_any_case(sb3_zips):
    """As SB3's class (``PPO``) or as ``train --algo`` (``ppo``): the same source."""
    path = sb3_zips["torque"]
    upper = ps.resolve(f"sb3:PPO:{path}")
    assert upper.target == ("ppo", path) == ps.resolve(f"sb3:ppo:{path}").target
    assert upper.spec == f"sb3:PPO:{path}" and upper().__class__.__name__ == "PPO"
    with pytest.raises(ps.PolicySpecError, match="with ALGO one of"):
        ps.resolve(f"sb3:Pp0:{path}")


def test_an_sb3_spec_needs_an_existing_file():
    with pytest.raises(ps.PolicySpecError, match="no model file /no/such.zip"):
        ps.resolve("sb3:ppo:/no/such.zip")


def test_module_attr_finds_a_module_of_the_working_directory(tmp_path, monkeypatch):
    """As under ``python -m``, though the ``phantom-mmac`` console script's sys.path lacks the
    working directory: it is appended."""
    (tmp_path / "byo_cwd_module.py").write_text("from byo_plugins import Spring as Here\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.delitem(sys.modules, "byo_cwd_module", raising=False)
    policy = ps.resolve("byo_cwd_module:Here")()
    assert type(policy).__name__ == "Spring" and sys.path[-1] == str(tmp_path)
    sys.modules.pop("byo_cwd_module")  # a module of a folder that goes away
