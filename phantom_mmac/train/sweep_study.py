"""The Optuna study of a sweep in its storage: opening it (checked against the sweep file),
the samplers, and the bookkeeping that makes a stopped sweep resumable as if it had never
stopped.

Each trial carries user attributes: ``sweep_folder`` (the sweep folder that ran it), ``run``
(its run folder), ``slot`` (0, 1, 2, ... in the order trials were first asked; a retry keeps
its trial's slot), ``train_seed``, ``seconds`` (wall time of its training and final evaluation),
and when it failed, ``failure`` (``error``: counts towards ``--trials``; ``interrupted``: it was
stopped and is retried) and ``error`` (one line). A trial left RUNNING by a killed sweep is
failed without a ``failure`` and retried too. A retry is an enqueued trial with the same
parameters and ``retry_of`` its number.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from phantom_mmac._io import jsonable
from phantom_mmac.train.sweep_config import Sweep
from phantom_mmac.train.tasks import TrainError

COUNTED_FAILURE = "error"


def masked(url: str) -> str:
    """``url`` with its password as ``***`` (for messages and files); ValueError if it is not
    a database URL."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        return make_url(url).render_as_string(hide_password=True)
    except ArgumentError:
        raise ValueError(f"not a database URL: {url!r}") from None


def first_difference(a: Any, b: Any, prefix: str = "") -> str | None:
    """The dotted path of the first place ``a`` and ``b`` (JSON data) differ, None if equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            where = f"{prefix}.{key}" if prefix else key
            if key not in a or key not in b:
                return where
            found = first_difference(a[key], b[key], where)
            if found:
                return found
        return None
    return None if a == b else (prefix or "(the whole definition)")


def open_study(storage: Any, sweep: Sweep, shown_url: str) -> Any:
    """The study ``sweep.study_name`` in ``storage``, created if absent, with the sweep's
    definition as its ``sweep`` user attribute. TrainError if it holds trials made otherwise,
    or was made with another definition (naming the first key that differs)."""
    import optuna

    identity = jsonable(sweep.identity())
    study = optuna.create_study(
        storage=storage,
        study_name=sweep.study_name,
        direction=sweep.direction,
        load_if_exists=True,
    )
    stored = study.user_attrs.get("sweep")
    name = f"study {sweep.study_name!r} in {shown_url}"
    if stored is None:
        if study.get_trials(deepcopy=False):
            raise TrainError(
                f"{name} was not made by phantom-mmac sweep; choose another study_name"
            )
        study.set_user_attr("sweep", identity)
    elif stored != identity:
        raise TrainError(
            f"{name} was made with another sweep definition ({first_difference(stored, identity)} "
            "differs); change study_name or --out for a new study"
        )
    return study


def make_sampler(sweep: Sweep, slot: int) -> Any:
    """The sampler of the trial in ``slot``: seeded ``sampler_seed + slot``, so a resumed sweep
    draws as an uninterrupted one (a sampler seeded once per process would repeat its first
    draws after every resume)."""
    import optuna

    seed = sweep.sampler_seed + slot
    if sweep.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=sweep.n_startup_trials)


def next_slot(study: Any) -> int:
    """The slot of a new (not retried) trial."""
    slots = [t.user_attrs.get("slot", -1) for t in study.get_trials(deepcopy=False)]
    return max(slots, default=-1) + 1


def fail_stale(study: Any, folder: Path) -> None:
    """Trials of ``folder`` left RUNNING by a killed sweep: FAIL (without a ``failure``: they
    do not count). Call it owning the folder: then no live process runs them."""
    from optuna.trial import TrialState

    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if t.user_attrs.get("sweep_folder") == str(folder):
            study.tell(t.number, state=TrialState.FAIL)


def requeue(study: Any, folder: Path) -> None:
    """Enqueue each trial of ``folder`` that was interrupted or killed and has no retry yet:
    the same parameters and slot (so the same train seed)."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    retried = {t.user_attrs.get("retry_of") for t in trials}
    for t in trials:
        if (
            t.state == TrialState.FAIL
            and t.user_attrs.get("failure") != COUNTED_FAILURE
            and t.user_attrs.get("sweep_folder") == str(folder)
            and t.number not in retried
            and "slot" in t.user_attrs
        ):
            study.enqueue_trial(
                t.params, user_attrs={"retry_of": t.number, "slot": t.user_attrs["slot"]}
            )


def counted(study: Any) -> int:
    """Finished trials that count towards ``--trials``: complete, or failed by an error."""
    from optuna.trial import TrialState

    return sum(
        t.state == TrialState.COMPLETE
        or (t.state == TrialState.FAIL and t.user_attrs.get("failure") == COUNTED_FAILURE)
        for t in study.get_trials(deepcopy=False)
    )


def trial_rows(study: Any, sweep: Sweep, folder: Path) -> list[dict[str, Any]]:
    """The study's trials as the rows of :mod:`~phantom_mmac.train.sweep_report` (run folders
    relative to ``folder`` when inside it)."""
    from optuna.trial import TrialState

    out = []
    for t in study.get_trials(deepcopy=False):
        run = t.user_attrs.get("run")
        if run is not None and Path(run).is_relative_to(folder):
            run = str(Path(run).relative_to(folder))
        failed = t.state == TrialState.FAIL
        error = t.user_attrs.get("error") or t.user_attrs.get("failure") or "killed"
        out.append(
            {
                "trial": t.number,
                "state": t.state.name,
                "value": t.value if t.state == TrialState.COMPLETE else None,
                "train_seed": t.user_attrs.get("train_seed"),
                "seconds": t.user_attrs.get("seconds"),
                "run": run,
                "error": error if failed else None,
                "params": {
                    p.path: p.decode(t.params[p.path]) for p in sweep.params if p.path in t.params
                },
            }
        )
    return out
