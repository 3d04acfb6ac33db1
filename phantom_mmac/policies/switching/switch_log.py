"""Per-env switch bookkeeping shared by both supervisors: active candidate, count, times.
"""

from __future__ import annotations

import numpy as np


# --------------------------------------------------------------------------------------------
class _SwitchLog:
    """Active candidate (−1 = CAC's adapted θ̂), switch count and switch times per env.

    Switch events are kept as arrays (env, episode, step), one block per step with switches,
    instead of per-env Python lists: Alg. 1 switches in a third of all env-steps, and a loop
    over those envs cost 4× CAC's whole step at n = 1024. Blocks are merged (and events of
    finished episodes dropped) when times are read or the block list grows long. Algorithm 2's
    compiled step updates ``active``, ``count`` and ``last_step`` itself and hands the envs
    that switched to :meth:`record`."""

    _MAX_BLOCKS = 4096

    def __init__(self, dt: float) -> None:
        self.dt = dt

    def allocate(self, n: int) -> None:
        self.active = np.full(n, -1, dtype=np.int64)
        self.count = np.zeros(n, dtype=np.int64)
        self.last_step = np.zeros(n, dtype=np.int64)  # step of the last reset / window start
        self._episode = np.zeros(n, dtype=np.int64)  # bumped at each reset of an env
        self._blocks: list[np.ndarray] = []  # (3, m): env, episode, step of m switches
        self._offsets: np.ndarray | None = None  # per-env slices of the merged block

    def reset(self, mask: np.ndarray) -> None:
        self.active[mask] = -1
        self.count[mask] = 0
        self.last_step[mask] = 0
        self._episode[mask] += 1  # the events of the old episode no longer count
        self._offsets = None

    def dwell_over(self, step: np.ndarray, dwell: float) -> np.ndarray:
        """Envs whose dwell since the last reset is over, ``(n,)`` bool (exact in steps)."""
        return (step - self.last_step) * self.dt >= dwell * (1.0 - 1e-12)

    def switch_to(self, rows: np.ndarray, index: np.ndarray, step: np.ndarray) -> None:
        """Make ``index`` active in envs ``rows`` (int arrays); count and time real changes."""
        changed = index != self.active[rows]
        self.active[rows] = index
        self.last_step[rows] = step[rows]
        switched = rows[changed]
        if switched.size:
            self.count[switched] += 1
            self.record(switched, step)

    def record(self, switched: np.ndarray, step: np.ndarray) -> None:
        """Log a switch of each env in ``switched`` (int array, already counted) at ``step``."""
        self._blocks.append(np.stack([switched, self._episode[switched], step[switched]]))
        self._offsets = None
        if len(self._blocks) > self._MAX_BLOCKS:
            self._merge()

    def times(self, i: int) -> list[float]:
        """Switch times of env ``i`` in its current episode [s], in order."""
        if not self._blocks:
            return []
        if self._offsets is None:
            self._merge()
        steps = self._blocks[0][2, self._offsets[i] : self._offsets[i + 1]]
        return np.round(steps * self.dt, 12).tolist()  # k·dt, not 4.8500000000000005

    def _merge(self) -> None:
        events = np.concatenate(self._blocks, axis=1)
        events = events[:, events[1] == self._episode[events[0]]]
        # Stable by env: within an env, events stay in time order (blocks are appended in time
        # order, and an earlier merge leaves its events ahead of later blocks).
        events = events[:, np.argsort(events[0], kind="stable")]
        self._blocks = [events]
        self._offsets = np.searchsorted(events[0], np.arange(len(self.count) + 1))
