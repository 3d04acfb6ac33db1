"""No function in the package takes more than 20 parameters (the compiled kernels included):
a kernel's data goes in named records (e.g. ``policies/switching/kernel.py``, ``envs/plant.py``),
so that two arguments of the same type cannot be swapped unnoticed.

Every module's source, the generated ones too, is parsed with ``ast``; nothing is imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numba
import numpy as np
import pytest

import phantom_mmac
from phantom_mmac.policies.base import SymmetricGain
from phantom_mmac.policies.switching.kernel import _delta_w_rows, gain_record

PACKAGE = Path(phantom_mmac.__file__).parent
MAX_PARAMETERS = 20


def parameter_counts(source: str) -> dict[str, int]:
    """``{"name (line)": parameters}`` of every function, method and lambda in ``source``:
    positional-only, positional, keyword-only, ``*args`` and ``**kwargs`` each count one."""
    counts = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            a = node.args
            n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs)
            n += (a.vararg is not None) + (a.kwarg is not None)
            counts[f"{getattr(node, 'name', 'lambda')} (line {node.lineno})"] = n
    return counts


def test_the_count_covers_every_kind_of_parameter():
    """The check is only as good as the count: all five kinds, nested and async functions,
    methods and lambdas."""
    source = (
        "def f(a, b, /, c, d=1, *args, e, f=2, **kw): pass\n"
        "class C:\n"
        "    def m(self, x):\n"
        "        def inner(): pass\n"
        "async def g(*, only): pass\n"
        "h = lambda p, q=0: p\n"
    )
    assert parameter_counts(source) == {
        "f (line 1)": 8,
        "m (line 3)": 2,
        "inner (line 4)": 0,
        "g (line 5)": 1,
        "lambda (line 6)": 2,
    }


def test_the_scan_reads_the_generated_modules_and_the_kernels():
    """The files the limit is about are among the scanned ones."""
    scanned = {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py")}
    assert {
        "policies/_regression_lanes.py",
        "policies/_robust_lanes.py",
        "policies/switching/kernel.py",
        "policies/robust.py",
        "envs/plant.py",
        "envs/integrator.py",
    } <= scanned


@pytest.mark.parametrize(
    "path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: p.relative_to(PACKAGE).as_posix()
)
def test_no_function_takes_more_than_20_parameters(path: Path):
    too_many = {
        name: n
        for name, n in parameter_counts(path.read_text(encoding="utf-8")).items()
        if n > MAX_PARAMETERS
    }
    assert not too_many, f"{path.relative_to(PACKAGE)}: {too_many} (at most {MAX_PARAMETERS})"


def test_gain_is_read_by_name_and_a_swapped_one_does_not_compile():
    """Γ reaches ΔW as a named record: γ_i in ``diag``, Γ⁻¹ in ``inverse``. ΔW computed with it
    equals ½(θ_i − θ_LS)ᵀΓ⁻¹(θ_i − θ_LS) − ½(θ̂ − θ_LS)ᵀΓ⁻¹(θ̂ − θ_LS), and a record with the two
    tables in each other's place is a typing error, not a wrong number."""
    rng = np.random.default_rng(3)
    g = rng.normal(size=(8, 8))
    gamma = 0.1 * (g @ g.T) + 0.1 * np.eye(8)
    full, diag = (
        gain_record(SymmetricGain(gamma)),
        gain_record(SymmetricGain(np.diag(np.diag(gamma)))),
    )
    assert not full.diagonal and diag.diagonal
    np.testing.assert_allclose(full.inverse @ gamma, np.eye(8), atol=1e-12)
    np.testing.assert_array_equal(diag.diag, np.diag(gamma))
    theta_i, theta_hat, theta_ls = (
        rng.normal(size=(1, 2, 8)),
        rng.normal(size=(1, 8)),
        rng.normal(size=(1, 8)),
    )
    for record, matrix in ((full, gamma), (diag, np.diag(np.diag(gamma)))):
        out = np.empty((1, 2))
        _delta_w_rows(theta_i, theta_hat, theta_ls, tuple(record), out)
        inv = np.linalg.inv(matrix)
        d, h = theta_i[0] - theta_ls[0], theta_hat[0] - theta_ls[0]
        expected = 0.5 * np.einsum("ki,ij,kj->k", d, inv, d) - 0.5 * h @ inv @ h
        np.testing.assert_allclose(out[0], expected, rtol=1e-10)
    swapped = (full.diagonal, full.inverse, full.diag)
    with pytest.raises(numba.core.errors.TypingError):
        _delta_w_rows(theta_i, theta_hat, theta_ls, swapped, np.empty((1, 2)))
