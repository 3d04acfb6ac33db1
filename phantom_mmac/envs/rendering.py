"""Matplotlib drawing of the arm for ``render_mode="rgb_array"`` and ``"human"``."""

from __future__ import annotations

import numpy as np

from phantom_mmac.envs.kinematics import link_points


class ArmRenderer:
    """Side view (z–y) and top view (z–x) of base, upper arm and forearm, with the reference tip."""

    def __init__(self, human: bool = False, size_px: int = 480) -> None:
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self._plt = plt
        self._human = human
        dpi = 96
        self.fig = plt.figure(figsize=(2 * size_px / dpi, size_px / dpi), dpi=dpi)
        if not human:
            FigureCanvasAgg(self.fig)
        self.axes = self.fig.subplots(1, 2)
        titles = (("side view", "z [m]", "y [m]"), ("top view", "z [m]", "x [m]"))
        self.lines, self.targets, self.texts = [], [], []
        for ax, (title, xl, yl) in zip(self.axes, titles, strict=True):
            ax.set_title(title)
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
            ax.set_xlim(-0.3, 0.15)
            ax.set_ylim(-0.2, 0.35)
            ax.set_aspect("equal")
            ax.grid(True, alpha=0.3)
            (line,) = ax.plot([], [], "o-", lw=4, color="tab:blue", label="arm")
            (target,) = ax.plot([], [], "x", ms=10, mew=2, color="tab:red", label="reference tip")
            self.lines.append(line)
            self.targets.append(target)
        self.axes[0].legend(loc="upper left", fontsize=8)
        self.time_text = self.axes[0].text(0.02, 0.02, "", transform=self.axes[0].transAxes)

    def draw(self, q: np.ndarray, q_des: np.ndarray, t: float) -> np.ndarray | None:
        pts = link_points(q)
        ref_tip = link_points(q_des)[2]
        for line, target, (a, b) in zip(self.lines, self.targets, ((2, 1), (2, 0)), strict=True):
            line.set_data(pts[:, a], pts[:, b])
            target.set_data([ref_tip[a]], [ref_tip[b]])
        self.time_text.set_text(f"t = {t:.2f} s")
        self.fig.canvas.draw()
        if self._human:
            self._plt.pause(0.001)
            return None
        rgba = np.asarray(self.fig.canvas.buffer_rgba())
        return np.array(rgba[..., :3])

    def close(self) -> None:
        self._plt.close(self.fig)
