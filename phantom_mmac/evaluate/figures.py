"""Figures in the style of the paper's Figs. 2–7, plus the ε study, the payload step and the
Monte-Carlo distributions. They read only traces and metrics."""

from __future__ import annotations

import io
from collections.abc import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from phantom_mmac.envs.dynamics import THETA_MEANINGS  # noqa: E402
from phantom_mmac.evaluate import oscillation  # noqa: E402
from phantom_mmac.evaluate.metrics import (  # noqa: E402
    CONVERGENCE_FRACTION,
    GRAVITY_PARAMETERS,
    convergence_time,
    parameter_energy,
)

JOINTS = ("joint 1 (base yaw)", "joint 2 (upper arm)", "joint 3 (forearm)")
STYLES = ("-", "--", ":", "-.")


def _png(fig: plt.Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def tracking_figure(traces: Mapping[str, Mapping[str, np.ndarray]], title: str) -> bytes:
    """Figs. 2 and 5: tracking error (top) and applied torque (bottom) per joint, episode 0."""
    fig, axes = plt.subplots(2, 3, figsize=(14, 6.5), sharex=True, layout="constrained")
    for style, (label, tr) in zip(STYLES, traces.items(), strict=False):
        t = tr["t"]
        for j in range(3):
            axes[0, j].plot(t, tr["error"][0, :, j], style, lw=1.1, label=label)
            axes[1, j].plot(t, tr["tau"][0, :, j], style, lw=1.1, label=label)
    axes[0, 0].set_ylabel("tracking error q - q_des [rad]")
    axes[1, 0].set_ylabel("applied torque [N m]")
    for j in range(3):
        axes[0, j].set_title(JOINTS[j])
        axes[1, j].set_xlabel("time [s]")
        for ax in axes[:, j]:
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=9)
    fig.suptitle(title)
    return _png(fig)


def _spectrum(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(f [Hz], amplitude)`` of the samples ``x (T,)`` taken every ``dt`` [s], Hann-windowed
    (amplitude in x's unit: a sine of amplitude A at a bin gives A); the 0 Hz bin left out."""
    window = np.hanning(x.size)
    amplitude = 2 * np.abs(np.fft.rfft(window * (x - x.mean()))) / window.sum()
    return np.fft.rfftfreq(x.size, dt)[1:], amplitude[1:]


def oscillation_figure(
    traces: Mapping[str, Mapping[str, np.ndarray]],
    title: str,
    cutoff: float = oscillation.OSCILLATION_CUTOFF,
) -> bytes:
    """Fig. 5 with its joint oscillation marked, per joint, episode 0 of each run: the tracking
    error e; its part above ``cutoff`` [Hz] (the zero-phase high-pass of ``oscillation``,
    whose RMS is the metric ``joint_oscillation``, in the legend); the applied torque; and the
    amplitude spectrum of e [rad] with the reference's (q_des, grey) and the oscillation band
    f > ``cutoff`` shaded. The spectra are of Hann-windowed samples: without a window the
    episode's start from rest leaks a 1/f tail that would hide the band's content."""
    fig, axes = plt.subplots(4, 3, figsize=(14, 11), layout="constrained")
    first = next(iter(traces.values()))
    dt = float(first["t"][1] - first["t"][0])
    for j in range(3):  # behind the errors' spectra
        f, reference = _spectrum(first["q_des"][0, :, j], dt)
        axes[3, j].loglog(f, reference, color="grey", lw=0.6, alpha=0.6, label="reference q_des")
    for style, (label, tr) in zip(STYLES, traces.items(), strict=False):
        t, valid = tr["t"], np.asarray(tr["valid"], dtype=bool)[:1]
        dt = float(t[1] - t[0])
        band = oscillation.high_pass(tr["error"][:1], valid, dt, cutoff)[0]
        kept = valid[0]
        for j in range(3):
            e = tr["error"][0, :, j]
            axes[0, j].plot(t, e, style, lw=1.0, label=label)
            rms = float(np.sqrt(np.nanmean(band[:, j] ** 2)))
            axes[1, j].plot(t, band[:, j], style, lw=0.9, label=f"{label}: RMS {rms:.2g} rad")
            axes[2, j].plot(t, tr["tau"][0, :, j], style, lw=1.0, label=label)
            axes[3, j].loglog(*_spectrum(e[kept], dt), style, lw=0.8, label=label)
    for j in range(3):
        axes[3, j].axvspan(cutoff, 0.5 / dt, color="tab:orange", alpha=0.15, lw=0)
        axes[3, j].axvline(cutoff, color="tab:orange", lw=1.0)
        axes[0, j].set_title(JOINTS[j])
        axes[1, j].set_title(f"e above {cutoff:g} Hz (joint oscillation)", fontsize=9)
        axes[3, j].set_xlabel("frequency [Hz] (shaded: the oscillation band)")
        axes[2, j].set_xlabel("time [s]")
        axes[1, j].legend(loc="upper right", fontsize=8)
        for ax in axes[:, j]:
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("tracking error q - q_des [rad]")
    axes[1, 0].set_ylabel(f"e above {cutoff:g} Hz [rad]")
    axes[2, 0].set_ylabel("applied torque [N m]")
    axes[3, 0].set_ylabel("amplitude [rad]")
    axes[0, 0].legend(loc="best", fontsize=9)
    axes[3, 0].legend(loc="lower left", fontsize=8)
    fig.suptitle(title)
    return _png(fig)


def parameter_figure(traces: Mapping[str, Mapping[str, np.ndarray]], title: str) -> bytes:
    """Figs. 3–4 and 6–7: θ̂1…θ̂8 against time for each run, with the plant's θ dotted, and
    (bottom) ½‖θ̂ − θ‖²_Γ⁻¹ relative to its value after the first step, for all parameters and
    for θ7, θ8 alone; each run's convergence time (below ``CONVERGENCE_FRACTION``, claim 8) is
    a vertical line in its style, in the θ panels (all parameters; θ7, θ8: their own) and at
    the bottom."""
    fig = plt.figure(figsize=(16, 9.5), layout="constrained")
    grid = fig.add_gridspec(3, 4, height_ratios=(1, 1, 0.9))
    axes = np.array([[fig.add_subplot(grid[r, c]) for c in range(4)] for r in range(2)])
    energy_axes = (fig.add_subplot(grid[2, :2]), fig.add_subplot(grid[2, 2:]))
    first = next(iter(traces.values()))
    for style, (label, tr) in zip(STYLES, traces.items(), strict=False):
        gamma = np.asarray(tr.get("gamma", np.full((8, 8), np.nan)), dtype=float)
        valid = np.asarray(tr["valid"], dtype=bool)[:1]
        times = []
        for ax, index in zip(energy_axes, (None, GRAVITY_PARAMETERS), strict=True):
            energy = parameter_energy(tr["theta_hat"][:1], tr["theta"][:1], gamma, index)
            (time,), (reached,) = convergence_time(energy, valid, tr["t"])
            times.append(time if reached else np.nan)
            (line,) = ax.semilogy(tr["t"], energy[0] / energy[0, 0], style, lw=1.1, label=label)
            if reached:
                ax.axvline(time, color=line.get_color(), ls=style, lw=0.9)
        for p, ax in enumerate(axes.flat):
            (line,) = ax.plot(tr["t"], tr["theta_hat"][0, :, p], style, lw=1.1, label=label)
            mark = times[1] if p in GRAVITY_PARAMETERS else times[0]
            if np.isfinite(mark):
                ax.axvline(mark, color=line.get_color(), ls=style, lw=0.8, alpha=0.7)
    for p, ax in enumerate(axes.flat):
        ax.plot(first["t"], first["theta"][0, :, p], "k:", lw=1.2, label="plant theta")
        unit = THETA_MEANINGS[p].split("[")[-1].rstrip("]")
        ax.set_title(f"theta{p + 1}", fontsize=10)
        ax.set_ylabel(f"[{unit}]")
        ax.grid(True, alpha=0.3)
    for ax, what in zip(energy_axes, ("all 8 parameters", "theta7, theta8"), strict=True):
        ax.axhline(CONVERGENCE_FRACTION, color="k", lw=0.8, ls=":")
        ax.set_title(
            f"1/2 |theta_hat - theta|^2_(Gamma^-1) / its value after the first step: {what} "
            f"(vertical lines: below {CONVERGENCE_FRACTION:g})",
            fontsize=9,
        )
        ax.set_xlabel("time [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(title + " (plant theta dotted; vertical lines: convergence times)")
    return _png(fig)


def epsilon_figure(points: Mapping[str, list[tuple[float, float, bool]]]) -> bytes:
    """Peak tracking error against ε per observer setting; unstable runs marked with x."""
    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    for style, (setting, rows) in zip(("o-", "s--", "^-.", "d:"), points.items(), strict=False):
        eps = [r[0] for r in rows]
        peak = [r[1] for r in rows]
        (line,) = ax.plot(eps, peak, style, label=setting)
        bad = [(e, p) for e, p, unstable in rows if unstable]
        if bad:
            ax.plot(*zip(*bad, strict=True), "x", ms=12, mew=2.5, color=line.get_color())
    ax.axvline(0.04, color="grey", lw=0.8)
    ax.axvline(0.05, color="grey", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("observer constant eps")
    ax.set_ylabel("peak tracking error, max over joints [rad]")
    ax.set_title("CAOFB against the observer constant (x: unstable)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=9)
    return _png(fig)


def payload_figure(
    traces: Mapping[str, Mapping[str, np.ndarray]],
    t_step: float,
    what: str = "payload step",
    title: str = "Sudden tip payload",
) -> bytes:
    """Norm of the tracking error against time around a sudden change (``what``, at
    ``t_step`` [s]: a payload or a friction step), episode 0."""
    fig, ax = plt.subplots(figsize=(11, 4.5), layout="constrained")
    for style, (label, tr) in zip(STYLES * 2, traces.items(), strict=False):
        ax.plot(tr["t"], np.linalg.norm(tr["error"][0], axis=-1), style, lw=1.0, label=label)
    ax.axvline(t_step, color="k", lw=0.8)
    ax.text(t_step, ax.get_ylim()[1] * 0.95, f" {what}", va="top")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("||q - q_des|| [rad]")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=9, ncol=2)
    ax.set_title(title)
    return _png(fig)


def distribution_figure(values: Mapping[str, Mapping[str, np.ndarray]], title: str) -> bytes:
    """Box plots per policy of Monte-Carlo metrics: ``values[metric][label] -> (n,)``."""
    metrics = list(values)
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 5), layout="constrained")
    axes = np.atleast_1d(axes)
    for ax, metric in zip(axes, metrics, strict=True):
        labels = list(values[metric])
        data = [np.asarray(values[metric][k], dtype=float) for k in labels]
        data = [d[np.isfinite(d)] for d in data]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=35, ha="right")
        ax.set_yscale("log")
        ax.set_ylabel(metric, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title)
    return _png(fig)


def learning_curve_figure(curve: Mapping[str, list], title: str) -> bytes:
    """Held-out return and RMS tracking error against training timesteps.

    ``curve``: ``timesteps`` (k,), ``mean_return`` (k,), and optionally ``tracking_rms`` (k, 3)
    [rad] and ``baseline_return`` (the base controller alone, a horizontal line)."""
    t = np.asarray(curve["timesteps"], dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), layout="constrained")
    axes[0].plot(t, curve["mean_return"], "o-", label="agent (held-out plants)")
    if curve.get("baseline_return") is not None:
        axes[0].axhline(
            curve["baseline_return"], color="k", ls="--", label="base controller alone (final eval)"
        )
    axes[0].set_ylabel("mean episode return")
    axes[0].legend(fontsize=9)
    if curve.get("tracking_rms"):
        rms = np.asarray(curve["tracking_rms"], dtype=float)
        for j in range(rms.shape[1]):
            axes[1].plot(t, rms[:, j], "o-", label=JOINTS[j])
        axes[1].set_ylabel("RMS tracking error [rad]")
        axes[1].legend(fontsize=9)
    for ax in axes:
        ax.set_xlabel("training timesteps")
        ax.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=10)
    return _png(fig)


def relative_change_heatmap(
    panels: Mapping[str, tuple[np.ndarray, list[str], list[str]]],
    title: str,
    limit: float = 0.5,
    group_size: int | None = None,
) -> bytes:
    """Heat maps of relative changes side by side, one per panel: ``panels[name] = (values
    (rows, cols), row labels, column labels)``, each cell annotated in percent. The colour
    scale is symmetric and clipped at ±``limit`` (green: negative, the first policy smaller;
    red: positive); NaN cells (not played) stay blank. ``group_size``: a separating line after
    every that many columns. A panel with the row labels of the one before shows them once."""
    n_rows = max(v.shape[0] for v, _, _ in panels.values())
    n_cols = max(v.shape[1] for v, _, _ in panels.values())
    fig, axes = plt.subplots(
        1,
        len(panels),
        figsize=(1.1 * n_cols * len(panels) + 4.5, 0.32 * n_rows + 2.2),
        layout="constrained",
        squeeze=False,
    )
    image, previous_rows = None, None
    for ax, (name, (values, rows, cols)) in zip(axes[0], panels.items(), strict=True):
        image = ax.imshow(
            np.ma.masked_invalid(values), cmap="RdYlGn_r", vmin=-limit, vmax=limit, aspect="auto"
        )
        for (i, j), v in np.ndenumerate(values):
            if np.isfinite(v):
                ax.text(j, i, f"{v:+.0%}", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(cols)), cols, fontsize=7)
        ax.set_yticks(range(len(rows)), [] if rows == previous_rows else rows, fontsize=7)
        previous_rows = rows
        for x in range(group_size or len(cols), len(cols), group_size or len(cols)):
            ax.axvline(x - 0.5, color="white", lw=3)
        ax.xaxis.tick_top()
        ax.set_title(name, fontsize=10)
    if image is not None:
        bar = fig.colorbar(image, ax=axes[0].tolist(), shrink=0.6)
        # signed cells for want of room; the bar says which way is better
        bar.set_label(
            f"Algorithm 2 against CAC: − lower (better), + higher (clipped at ±{limit:.0%})"
        )
    fig.suptitle(title)
    return _png(fig)
