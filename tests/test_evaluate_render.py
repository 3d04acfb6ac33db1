"""Figures drawn on a pool of processes are the figures drawn here, byte for byte."""

from __future__ import annotations

import numpy as np
import pytest

from phantom_mmac.evaluate import figures
from phantom_mmac.evaluate.render import rendering


def _jobs() -> list:
    """Three small figures of made-up traces, and a file name for each."""
    steps = 400
    t = np.arange(1, steps + 1) * 0.005
    e = 0.01 * np.sin(2 * np.pi * t)[None, :, None] * np.ones((1, 1, 3))
    traces = {"t": t, "error": e, "q_des": e, "tau": 3 * e, "valid": np.ones((1, steps), bool)}
    pair = {"a": traces, "b": {**traces, "error": 0.5 * e}}
    points = {"euler, delay=0": [(0.03, 0.1, True), (0.04, 0.05, False)]}
    return [
        ("tracking.png", figures.tracking_figure, (pair, "two runs")),
        ("oscillation.png", figures.oscillation_figure, (pair, "two runs")),
        ("epsilon.png", figures.epsilon_figure, (points,)),
    ]


def test_a_pool_renders_the_bytes_this_process_renders_in_the_jobs_order():
    jobs = _jobs()
    with rendering(jobs, workers=1) as here:
        expected = here()
    with rendering(jobs, workers=2) as pooled:
        got = pooled()
    assert list(got) == ["tracking.png", "oscillation.png", "epsilon.png"]
    assert got == expected
    assert all(png[:8] == b"\x89PNG\r\n\x1a\n" for png in got.values())


def test_a_figure_that_fails_on_the_pool_raises_its_error_in_the_caller():
    jobs = [*_jobs()[:1], ("broken.png", figures.epsilon_figure, ({"x": [(1.0,)]},))]
    with pytest.raises(IndexError), rendering(jobs, workers=2) as pooled:  # (eps, peak) lacks peak
        pooled()
