"""Policies from anywhere: a spec, an object or a factory → a :class:`PolicySource`.

A spec is one of (tried in this order):

- a built-in name (``pd``, ``mm_instant``, …): ``make_policy(name)`` with the defaults of
  ``phantom-mmac evaluate``;
- ``residual:PATH``, ``switching:PATH``, ``zoo:FOLDER``: a learned agent of this package;
- ``sb3:ALGO:PATH``: a plain Stable-Baselines3 zip on the torque env, ``ALGO.load(PATH)``
  (``ppo``, ``sac``, ``td3``, ``dqn``, in any case: ``PPO`` too; no observation
  normalisation: use ``zoo:`` for that);
- a name of the entry-point group ``phantom_mmac.policies``: what an installed package
  registers (a built-in name wins over an entry point of the same name);
- ``module:attr`` (``attr`` may be dotted): an object of an importable module (the working
  directory is searched too, after ``sys.path``).

Nothing is imported or loaded until the policy is built.

What an entry point or ``module:attr`` names is a policy object (anything with SB3's
``predict``), used as is, or a zero-argument callable returning one (a class counts). A
package registers its controllers in its ``pyproject.toml``::

    [project.entry-points."phantom_mmac.policies"]
    my_pid = "my_package.control:PID"

A source is a zero-argument factory (``source()`` builds the policy) that pickles as its spec,
so worker processes rebuild it themselves. Every failure to build — a module that does not
import, a factory that raises or returns no ``predict``, an SB3 model whose spaces are not the
env's — is a :class:`PolicySpecError` (a ValueError) whose one line names the spec and the
cause; :func:`checked_policy` finds them before any episode.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.metadata
import keyword
import os
import pickle
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from phantom_mmac.evaluate.scenarios import LEARNED_KINDS, PolicyRun, default_run
from phantom_mmac.policies.contract import PolicyContractError, check_policy, is_policy
from phantom_mmac.policies.registry import POLICY_DESCRIPTIONS, POLICY_NAMES

ENTRY_POINT_GROUP = "phantom_mmac.policies"
SB3_PREFIX = "sb3"

BUILT_IN = "built-in"
LEARNED = "learned agent"
SB3 = "Stable-Baselines3 zip"
ENTRY_POINT = "entry point"
IMPORTED = "import path"
GIVEN = "object"  # a Python object handed to compare(): plays in the calling process

#: the spec forms beyond the names, as :func:`list_policies` shows them
SPEC_FORMS: dict[str, str] = {
    "residual:PATH": "a learned residual agent of `phantom-mmac train` (its .zip and .json)",
    "switching:PATH": "a learned switching agent of `phantom-mmac train`",
    "zoo:FOLDER": "an rl-zoo3 run folder of a direct-torque agent",
    "sb3:ALGO:PATH": "a plain Stable-Baselines3 zip on the torque env, ALGO.load(PATH)",
    "module:attr": "an importable policy object, or a zero-argument callable returning one",
}


# control steps of each contract-check episode (0.2 s): enough to see state kept across an
# episode_start and a batch that differs from its envs alone, cheap before every run
CHECK_STEPS = 40

class PolicySpecError(ValueError):
    """A policy that cannot be used: ``spec`` what was named, ``cause`` why (one line)."""

    def __init__(self, spec: str, cause: str) -> None:
        super().__init__(f"policy {spec}: {cause}")
        self.spec = spec
        self.cause = cause


@dataclasses.dataclass(frozen=True)
class PolicyInfo:
    """One entry of :func:`list_policies`. ``stateful``: whether the policy keeps state
    between steps (None: not known without building it)."""

    name: str
    description: str
    origin: str
    stateful: bool | None


@dataclasses.dataclass(frozen=True)
class PolicySource:
    """A resolved spec: ``kind`` is one of the module's kinds (``BUILT_IN``, ``LEARNED``, …);
    ``target`` what the kind needs (the name, ``(kind, path)``, ``(algo, path)``, the entry
    point's name, ``(module, attr)``, or the object for ``GIVEN``)."""

    spec: str
    kind: str
    target: Any

    def __call__(self) -> Any:
        """Build the policy; PolicySpecError naming the spec and the cause if that fails."""
        try:
            built = _BUILDERS[self.kind](self.target)
        except PolicySpecError:
            raise
        except Exception as err:
            raise PolicySpecError(self.spec, _cause(err)) from err
        if not is_policy(built):
            raise PolicySpecError(
                self.spec, f"built a {type(built).__name__}, which has no predict()"
            )
        return built

    @property
    def picklable(self) -> bool:
        """Whether worker processes can rebuild it: not a live policy object (its state stays
        with the caller), nor a factory that does not pickle (a lambda, a closure) or pickles
        as a reference into ``__main__`` (a script's or a notebook's, which a spawned worker
        cannot import: its task would never start)."""
        if self.kind != GIVEN:
            return True
        if is_policy(self.target):
            return False
        try:
            data = pickle.dumps(self.target)
        except Exception:
            return False
        return b"__main__" not in data

    def run(self, label: str) -> PolicyRun:
        """The evaluation run of this policy under ``label``: built-in names and learned agents
        as ``phantom-mmac evaluate --policy`` plays them, the rest through their factory."""
        if self.kind == BUILT_IN:
            return dataclasses.replace(default_run(self.target), label=label)
        if self.kind == LEARNED:
            kind, path = self.target
            return PolicyRun(label, kind, model_path=path)
        return PolicyRun(label, self.spec, factory=self)


def _cause(err: BaseException) -> str:
    lines = str(err).strip().splitlines()
    return type(err).__name__ + (f": {lines[0]}" if lines else "")


def _instantiate(obj: Any) -> Any:
    """A policy object as is; a callable (function, class) called without arguments."""
    if is_policy(obj):
        return obj
    if callable(obj):
        return obj()
    raise TypeError(f"names a {type(obj).__name__}: neither a policy nor a callable")


def _builtin(name: str) -> Any:
    from phantom_mmac.policies import make_policy

    return make_policy(name, **dict(default_run(name).overrides))


def _learned(target: tuple[str, str]) -> Any:
    from phantom_mmac.train.agents import load_learned_policy

    return load_learned_policy(*target)


def _sb3(target: tuple[str, str]) -> Any:
    from phantom_mmac.train.agents import load_plain_model

    return load_plain_model(*target)


def _entry_point(name: str) -> Any:
    found = [
        ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == name
    ]
    if not found:
        raise LookupError(f"no entry point {name!r} in group {ENTRY_POINT_GROUP}")
    return _instantiate(found[0].load())


def _search_working_directory() -> None:
    """Let ``module:attr`` name a module of the working directory, as ``python -m
    phantom_mmac.cli`` finds it (its ``sys.path`` starts with the working directory; the
    ``phantom-mmac`` console script's does not). Appended, so that a file of the working
    directory never shadows an installed module."""
    cwd = os.getcwd()
    if "" not in sys.path and cwd not in sys.path:
        sys.path.append(cwd)


def _imported(target: tuple[str, str]) -> Any:
    module, attr = target
    _search_working_directory()
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return _instantiate(obj)


_BUILDERS: dict[str, Callable[[Any], Any]] = {
    BUILT_IN: _builtin,
    LEARNED: _learned,
    SB3: _sb3,
    ENTRY_POINT: _entry_point,
    IMPORTED: _imported,
    GIVEN: _instantiate,
}


def _entry_point_names() -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def _dotted(text: str) -> bool:
    return bool(text) and all(
        p.isidentifier() and not keyword.iskeyword(p) for p in text.split(".")
    )


def resolve(spec: str) -> PolicySource:
    """The source of ``spec`` (module docstring), without importing or loading anything; a
    PolicySpecError for a malformed spec, an unknown name or a model path that is not there."""
    if not isinstance(spec, str) or not spec.strip():
        raise PolicySpecError(repr(spec), "expected a non-empty spec string")
    if spec in POLICY_NAMES:
        return PolicySource(spec, BUILT_IN, spec)
    head, sep, rest = spec.partition(":")
    if sep and head in LEARNED_KINDS:
        path = Path(rest)
        if not rest or not (path.is_dir() if head == "zoo" else path.is_file()):
            what = "folder" if head == "zoo" else "file"
            raise PolicySpecError(spec, f"no model {what} {rest or '(none given)'}")
        return PolicySource(spec, LEARNED, (head, rest))
    if sep and head == SB3_PREFIX:
        algo, sep2, path = rest.partition(":")
        from phantom_mmac.train.agents import ALGORITHMS

        # ALGO as SB3's class (PPO) or as train's --algo (ppo)
        if not sep2 or algo.lower() not in ALGORITHMS:
            raise PolicySpecError(spec, f"expected sb3:ALGO:PATH with ALGO one of {ALGORITHMS}")
        if not Path(path).is_file():
            raise PolicySpecError(spec, f"no model file {path or '(none given)'}")
        return PolicySource(spec, SB3, (algo.lower(), path))
    if spec in _entry_point_names():
        return PolicySource(spec, ENTRY_POINT, spec)
    if sep and _dotted(head) and _dotted(rest):
        return PolicySource(spec, IMPORTED, (head, rest))
    raise PolicySpecError(
        spec,
        "unknown policy; expected a built-in name (" + ", ".join(POLICY_NAMES) + "), an entry "
        f"point of {ENTRY_POINT_GROUP}, or one of " + ", ".join(SPEC_FORMS),
    )


def as_source(policy: Any, label: str = "") -> PolicySource:
    """A source for what ``compare`` accepts: a spec string, a source, a policy object or a
    zero-argument factory (its spec text ``module:qualname``, or ``label`` if given)."""
    if isinstance(policy, PolicySource):
        return policy
    if isinstance(policy, str):
        return resolve(policy)
    if is_policy(policy) or callable(policy):
        text = label or _qualified(policy)
        return PolicySource(text, GIVEN, policy)
    raise PolicySpecError(
        label or repr(policy),
        f"expected a spec, a policy with predict() or a factory, got {type(policy).__name__}",
    )


def _qualified(obj: Any) -> str:
    target = obj if callable(obj) and not is_policy(obj) else type(obj)
    return f"{getattr(target, '__module__', '?')}:{getattr(target, '__qualname__', '?')}"


def check_spaces(policy: Any, env: Any, spec: str) -> None:
    """PolicySpecError naming what does not match when ``policy`` declares spaces (an SB3
    model's ``observation_space``, ``action_space``) other than the env's; nothing to check
    for a policy that declares none."""
    for what in ("observation", "action"):
        theirs = getattr(policy, f"{what}_space", None)
        if theirs is None:
            continue
        ours = getattr(env, f"single_{what}_space", None) or getattr(env, f"{what}_space")
        if not _same_box(theirs, ours):
            raise PolicySpecError(
                spec, f"its {what} space {theirs} does not match the env's {ours}"
            )


def _same_box(a: Any, b: Any) -> bool:
    if type(a) is not type(b) or getattr(a, "shape", None) != getattr(b, "shape", None):
        return False
    if isinstance(a, gym.spaces.Box):
        return bool(np.array_equal(a.low, b.low) and np.array_equal(a.high, b.high))
    return a == b


def checked_policy(
    source: PolicySource, env_id: str, env_kwargs: Mapping[str, Any] | None = None
) -> Any:
    """Build ``source`` once (a given policy object is taken as is), check it against the
    spaces of ``env_id`` (with ``env_kwargs``), then its contract with
    :func:`~phantom_mmac.policies.contract.check_policy` (short episodes of randomized plants,
    on fresh copies: a factory's new builds, a given object's deep copies, so its own state is
    untouched): the policy, or a PolicySpecError before any episode."""
    policy = source()
    env = gym.make(env_id, **dict(env_kwargs or {}))
    try:
        check_spaces(policy, env, source.spec)
    finally:
        env.close()
    try:
        check_policy(source if source.kind != GIVEN else copy.deepcopy(policy), steps=CHECK_STEPS)
    except (PolicySpecError, PolicyContractError) as err:
        raise PolicySpecError(source.spec, f"breaks the policy contract: {err}") from None
    return policy


def _first_line(obj: Any) -> str:
    doc = getattr(obj, "__doc__", None) or ""
    lines = doc.strip().splitlines()
    return lines[0].strip() if lines else ""


def list_policies() -> list[PolicyInfo]:
    """Every policy name available here, with a one-line description, where it comes from and
    whether it is stateful: the built-in controllers (all stateful: at least a velocity
    estimate), the entry points of installed packages (loaded to read their docstring and a
    ``stateful`` attribute, if any; one that does not load says why), the shipped learned
    agents when the ``rl`` extra is installed, and the spec forms."""
    out = [PolicyInfo(n, POLICY_DESCRIPTIONS[n], BUILT_IN, True) for n in POLICY_NAMES]
    for name, ep in sorted(_entry_point_names().items()):
        dist = getattr(ep, "dist", None)
        origin = f"{ENTRY_POINT} ({dist.name} {dist.version})" if dist else ENTRY_POINT
        if name in POLICY_NAMES:
            out.append(PolicyInfo(name, "shadowed by the built-in of that name", origin, None))
            continue
        try:
            obj = ep.load()
        except Exception as err:
            out.append(PolicyInfo(name, f"cannot be loaded: {_cause(err)}", origin, None))
            continue
        stateful = getattr(obj, "stateful", None)
        described = _first_line(obj) or _first_line(type(obj)) or ep.value
        out.append(
            PolicyInfo(name, described, origin, stateful if stateful is None else bool(stateful))
        )
    from phantom_mmac.pretrained import rl_available, shipped_agents

    if rl_available():
        for kind, path in shipped_agents():
            out.append(
                PolicyInfo(f"{kind}:{path}", f"shipped {kind} agent {path.stem}", LEARNED, True)
            )
    out += [PolicyInfo(form, text, "spec form", None) for form, text in SPEC_FORMS.items()]
    return out
