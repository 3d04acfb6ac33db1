"""Shared assertion for the tests that compare an SB3 VecEnv with DummyVecEnv step by step."""

from __future__ import annotations

import numpy as np


def assert_same_step(ours, theirs, k):
    """``ours`` and ``theirs`` are ``(obs, rewards, dones, infos)`` of step ``k``: equal bit for
    bit, with the same dtypes and the same info keys and types."""
    for a, b, name in zip(ours[:3], theirs[:3], ("obs", "rewards", "dones"), strict=True):
        assert a.dtype == b.dtype, (k, name)
        np.testing.assert_array_equal(a, b, err_msg=f"step {k}: {name}")
    for i, (mine, ref) in enumerate(zip(ours[3], theirs[3], strict=True)):
        assert set(mine) == set(ref), (k, i, set(mine) ^ set(ref))
        for key in ref:
            assert type(mine[key]) is type(ref[key]), (k, i, key)
            np.testing.assert_array_equal(mine[key], ref[key], err_msg=f"step {k} env {i} {key}")
