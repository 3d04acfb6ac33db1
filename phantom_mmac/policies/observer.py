"""Joint-velocity sources for encoder-only control: backward difference and the observer (3).

The environment measures joint angles only (quantized encoders), so a controller estimates q̇.
Both sources keep per-env state for a batch of ``n_envs`` environments and share the interface
of :class:`VelocitySource`:

* ``reset(n_envs)`` allocates the state for ``n_envs`` envs and re-initialises all of them;
  ``reset(n_envs, mask)`` re-initialises only the envs where ``mask (n_envs,)`` is True and
  leaves the others untouched.
* ``update(q_meas, q_des, dq_des) -> (q_hat, dq_hat)``, once per control step: the measured angles
  and the reference angle and velocity in, the estimates of q and q̇ to use in the control law
  at this step out. Every array is float64 ``(n_envs, n_joints)``, in rad and rad/s.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm

from phantom_mmac._validate import integer, real_scalar

DISCRETIZATIONS = ("euler", "exact")


def _as_batch(name: str, x: ArrayLike, n_envs: int, n_joints: int) -> np.ndarray:
    """``x`` as float64 ``(n_envs, n_joints)``, else ValueError naming ``name``."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "iuf" or arr.shape != (n_envs, n_joints):
        raise ValueError(
            f"{name} must be a real array of shape ({n_envs}, {n_joints}), got shape {arr.shape}"
        )
    return arr.astype(np.float64, copy=False)


class VelocitySource(ABC):
    """Per-env batched state, its ``reset`` bookkeeping and the ``update`` interface.

    ``dt``: control period [s], > 0. ``n_joints``: joints per env, ≥ 1.
    """

    def __init__(self, dt: float, n_joints: int = 3) -> None:
        self._dt = real_scalar("dt", dt, positive=True)
        self._n_joints = integer("n_joints", n_joints)
        self._n_envs: int | None = None

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def n_joints(self) -> int:
        return self._n_joints

    @property
    def n_envs(self) -> int | None:
        """Allocated batch size, ``None`` before the first :meth:`reset`."""
        return self._n_envs

    def reset(
        self,
        n_envs: int,
        mask: ArrayLike | None = None,
        q_meas: ArrayLike | None = None,
        q_des: ArrayLike | None = None,
        dq_des: ArrayLike | None = None,
    ) -> None:
        """Allocate (``mask=None``) or re-initialise the envs selected by ``mask (n_envs,)`` bool.

        ``q_meas``, ``q_des``, ``dq_des``: optional ``(n_envs, n_joints)`` measurement and reference
        at the reset [rad, rad/s], for the whole batch (rows outside ``mask`` are ignored);
        ``q_meas`` and ``q_des`` go together. What a source does with them is described by the
        subclass; ``dq_des`` is checked but needed by neither (both start from q̇ estimate = q̇_d).
        """
        n_envs = integer("n_envs", n_envs)
        if mask is None:
            rows = np.ones(n_envs, dtype=bool)
        else:
            if self._n_envs != n_envs:
                raise ValueError(
                    f"n_envs must equal the allocated batch size {self._n_envs} when a mask is "
                    f"given, got {n_envs}"
                )
            rows = np.asarray(mask)
            if rows.dtype != bool or rows.shape != (n_envs,):
                raise ValueError(f"mask must be a boolean array of shape ({n_envs},), got {mask!r}")
        if (q_meas is None) != (q_des is None):
            raise ValueError("q_meas and q_des must be given together (or neither) at a reset")
        # Validate everything before touching the state, so a bad call leaves it as it was.
        q_meas, q_des, _ = (
            None if x is None else _as_batch(name, x, n_envs, self._n_joints)
            for name, x in (("q_meas", q_meas), ("q_des", q_des), ("dq_des", dq_des))
        )
        if mask is None:
            self._allocate(n_envs)
            self._n_envs = n_envs
        self._reinit(rows, q_meas, q_des)

    def update(
        self, q_meas: ArrayLike, q_des: ArrayLike, dq_des: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control step: returns ``(q_hat, dq_hat)``, each ``(n_envs, n_joints)``."""
        q = self._batch("q_meas", q_meas)
        q_ref = self._batch("q_des", q_des)
        return self._advance(q, q_ref, self._batch("dq_des", dq_des))

    @abstractmethod
    def _advance(
        self, q_meas: np.ndarray, q_des: np.ndarray, dq_des: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` of inputs already checked: float64 ``(n_envs, n_joints)`` each, after
        :meth:`reset` (a policy's slices of its validated observation)."""

    @abstractmethod
    def _allocate(self, n_envs: int) -> None:
        """Create the state arrays for ``n_envs`` envs."""

    @abstractmethod
    def _reinit(
        self, rows: np.ndarray, q_meas: np.ndarray | None, q_des: np.ndarray | None
    ) -> None:
        """Re-initialise the envs ``rows`` (bool ``(n_envs,)``); measurement as in :meth:`reset`."""

    def _batch(self, name: str, x: ArrayLike) -> np.ndarray:
        if self._n_envs is None:
            raise RuntimeError(f"{type(self).__name__}: call reset(n_envs) before update")
        return _as_batch(name, x, self._n_envs, self._n_joints)


class BackwardDifference(VelocitySource):
    """q_hat = q_meas, dq_hat = (q_meas − q_prev)/dt: what the paper uses for state feedback.

    On the first update after an env's reset there is no previous sample; dq_hat is then the
    reference velocity ``dq_des``, the best prior since an episode starts on the reference. The
    reset's ``q_meas``, ``q_des``, ``dq_des`` are accepted for a common interface and not used: the
    reset observation is normally also the first update's, which would give dq_hat = 0.
    """

    def _allocate(self, n_envs: int) -> None:
        self._q_prev = np.zeros((n_envs, self._n_joints))
        self._has_prev = np.zeros(n_envs, dtype=bool)

    def _reinit(
        self, rows: np.ndarray, q_meas: np.ndarray | None, q_des: np.ndarray | None
    ) -> None:
        self._has_prev[rows] = False

    def _advance(
        self, q: np.ndarray, q_des: np.ndarray, dq_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(q_meas, backward-difference velocity)``, each ``(n_envs, n_joints)``."""
        dq_hat = np.where(self._has_prev[:, None], (q - self._q_prev) / self._dt, dq_ref)
        self._q_prev[...] = q
        self._has_prev[:] = True
        return q.copy(), dq_hat


class HighGainObserver(VelocitySource):
    """The paper's linear high-gain observer (3) on the tracking error e1 = q − q_des, per joint:

        ê1' = ê2 + (H1/ε)(e1 − ê1),    ê2' = (H2/ε²)(e1 − ê1),

    so x = (ê1, ê2) obeys x' = A x + B e1 with A = [[−H1/ε, 1], [−H2/ε², 0]], B = [H1/ε, H2/ε²],
    Hurwitz for H1, H2, ε > 0 (characteristic polynomial s² + (H1/ε)s + H2/ε²). The estimates
    are q_hat = q_des + ê1 and dq_hat = dq_des + ê2.

    Arguments: ``dt`` [s] > 0; ``h1``, ``h2`` (dimensionless) > 0, scalars or ``(n_joints,)``;
    ``epsilon`` [s] > 0; ``discretization``, with the measured e1_k held over the period:

    * ``"euler"``: x_{k+1} = x_k + dt·(A x_k + B e1_k), as a sampled implementation runs it;
    * ``"exact"``: x_{k+1} = A_d x_k + B_d e1_k, A_d = expm(A dt), B_d = A⁻¹(A_d − I)B (the
      exact zero-order-hold solution).

    Stability of the discretised error dynamics x̃_{k+1} = F x̃_k (x̃ = x − (e1, ė1)): with the
    poles s of s² + (H1/ε)s + H2/ε², Euler's F = I + dt·A has eigenvalues 1 + dt·s, stable iff
    every |1 + dt·s| < 1, i.e. (r = dt/ε) r < 4/(H1 + √(H1² − 4H2)) for real poles
    (H1² ≥ 4H2) and r < H1/H2 for complex ones; with the paper's H1 = 15, H2 = 5 at dt = 5 ms
    that is ε > 0.03665 s. The exact map's eigenvalues e^{s·dt} have modulus e^{Re(s)·dt} < 1
    for every ε > 0. An unstable choice raises ``ValueError`` (:meth:`min_epsilon` gives the
    bound) unless ``allow_unstable`` (for studies of the instability itself).

    One-step convention: ``update`` takes the current measurement e1_k and returns x_{k+1}, for
    use in the control law right away, so the estimate already contains the newest sample.

    Reset: ê1 = e1 measured at the reset, ê2 = 0 (velocity estimate = reference velocity). If
    the reset gets no ``q_meas``/``q_des``, the env is initialised so from its next update's
    measurement before that update's step, which gives the same result when the reset
    observation is the first update's.
    """

    def __init__(
        self,
        dt: float,
        n_joints: int = 3,
        h1: float | ArrayLike = 15.0,
        h2: float | ArrayLike = 5.0,
        epsilon: float = 0.05,
        discretization: str = "euler",
        allow_unstable: bool = False,
    ) -> None:
        super().__init__(dt, n_joints)
        self._epsilon = real_scalar("epsilon", epsilon, positive=True)
        self._h1 = self._gain("h1", h1)
        self._h2 = self._gain("h2", h2)
        if discretization not in DISCRETIZATIONS:
            raise ValueError(
                f"discretization must be one of {DISCRETIZATIONS}, got {discretization!r}"
            )
        self._discretization = discretization
        eps, n = self._epsilon, self._n_joints
        a = np.zeros((n, 2, 2))
        a[:, 0, 0] = -self._h1 / eps
        a[:, 0, 1] = 1.0
        a[:, 1, 0] = -self._h2 / eps**2
        b = np.stack([self._h1 / eps, self._h2 / eps**2], axis=-1)
        self._a = a
        if discretization == "euler":
            self._f = np.eye(2) + self._dt * a
            self._g = self._dt * b
        else:
            # expm of the augmented [[A, B], [0, 0]]·dt holds A_d and ∫₀^dt e^{Aτ}dτ·B = B_d
            # without inverting A.
            aug = np.zeros((n, 3, 3))
            aug[:, :2, :2] = a
            aug[:, :2, 2] = b
            phi = np.stack([expm(m * self._dt) for m in aug])
            self._f = phi[:, :2, :2]
            self._g = phi[:, :2, 2]
        if not allow_unstable:
            self._check_stable()

    def min_epsilon(self) -> float:
        """The smallest ε [s] (exclusive) for which the discretised error dynamics are stable
        at this dt, H1, H2 (the class docstring derives it); 0 for ``"exact"``."""
        if self._discretization == "exact":
            return 0.0
        h1, h2 = self._h1, self._h2
        disc = h1**2 - 4.0 * h2
        r_max = np.where(disc >= 0, 4.0 / (h1 + np.sqrt(np.maximum(disc, 0.0))), h1 / h2)
        return float(np.max(self._dt / r_max))

    def _check_stable(self) -> None:
        modulus = np.abs(self.discrete_poles).max()
        if np.all(np.isfinite(self._f)) and np.all(np.isfinite(self._g)) and modulus < 1.0:
            return
        if self._discretization == "exact":  # stable in exact arithmetic: lost to rounding
            raise ValueError(
                f"epsilon = {self._epsilon:g} s: the exact observer map at dt = {self._dt:g} s "
                f"is not representable in float64 (pole modulus {modulus:.3g})"
            )
        raise ValueError(
            f"epsilon = {self._epsilon:g} s must be > {self.min_epsilon():.5g} s for the "
            f"forward-Euler observer at dt = {self._dt:g} s with H1 = {self._h1.tolist()}, "
            f"H2 = {self._h2.tolist()}: its error map I + dt*A is stable iff every pole s has "
            "|1 + dt*s| < 1, i.e. dt/eps < 4/(H1 + sqrt(H1^2 - 4 H2)) (real poles) or "
            f"dt/eps < H1/H2 (complex); here the largest |z| is {modulus:.4g}. Use a larger "
            "epsilon or discretization='exact' (stable for every epsilon > 0)"
        )

    def _gain(self, name: str, value: float | ArrayLike) -> np.ndarray:
        arr = np.asarray(value)
        if arr.dtype.kind not in "iuf" or arr.shape not in ((), (self._n_joints,)):
            raise ValueError(
                f"{name} must be a real scalar or ({self._n_joints},) array, got {value!r}"
            )
        arr = np.broadcast_to(arr.astype(np.float64), (self._n_joints,)).copy()
        if not np.all(np.isfinite(arr)) or not np.all(arr > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        arr.flags.writeable = False
        return arr

    @property
    def h1(self) -> np.ndarray:
        """H1 per joint, ``(n_joints,)``."""
        return self._h1

    @property
    def h2(self) -> np.ndarray:
        """H2 per joint, ``(n_joints,)``."""
        return self._h2

    @property
    def epsilon(self) -> float:
        """ε [s]."""
        return self._epsilon

    @property
    def discretization(self) -> str:
        return self._discretization

    @property
    def poles(self) -> np.ndarray:
        """Continuous-time poles [1/s], complex ``(n_joints, 2)``, slowest (largest real) first."""
        return np.sort_complex(np.linalg.eigvals(self._a))[:, ::-1]

    @property
    def discrete_poles(self) -> np.ndarray:
        """Eigenvalues of the per-step state map, complex ``(n_joints, 2)``, largest |z| first.

        The map is I + dt·A for ``"euler"`` and A_d = expm(A dt) for ``"exact"``.

        The discretisation is stable iff all |z| < 1; the error decays like |z_slow|^k.
        """
        z = np.linalg.eigvals(self._f).astype(np.complex128)
        return np.take_along_axis(z, np.argsort(-np.abs(z), axis=1, kind="stable"), axis=1)

    def _allocate(self, n_envs: int) -> None:
        self._e1_hat = np.zeros((n_envs, self._n_joints))
        self._e2_hat = np.zeros((n_envs, self._n_joints))
        self._pending = np.zeros(n_envs, dtype=bool)

    def _reinit(
        self, rows: np.ndarray, q_meas: np.ndarray | None, q_des: np.ndarray | None
    ) -> None:
        if q_meas is None:
            self._pending[rows] = True
            return
        self._e1_hat[rows] = (q_meas - q_des)[rows]
        self._e2_hat[rows] = 0.0
        self._pending[rows] = False

    def _advance(
        self, q: np.ndarray, q_ref: np.ndarray, dq_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance one period with e1 = q_meas − q_des; returns ``(q_des + ê1, dq_des + ê2)``."""
        e1 = q - q_ref
        if self._pending.any():
            self._e1_hat[self._pending] = e1[self._pending]
            self._e2_hat[self._pending] = 0.0
            self._pending[:] = False
        f, g = self._f, self._g
        x1, x2 = self._e1_hat, self._e2_hat
        self._e1_hat = f[:, 0, 0] * x1 + f[:, 0, 1] * x2 + g[:, 0] * e1
        self._e2_hat = f[:, 1, 0] * x1 + f[:, 1, 1] * x2 + g[:, 1] * e1
        return q_ref + self._e1_hat, dq_ref + self._e2_hat
