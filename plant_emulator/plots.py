"""Closed-loop figures: time traces, and seat/floor acceleration spectra with Wk drawn over them."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from firmware_py.fieldlog.comfort import wk_weighting  # noqa: E402
from firmware_py.runtime.timing import CONTROL_PERIOD_S  # noqa: E402


def time_traces(cols: dict[str, np.ndarray], path: Path, title: str) -> Path:
    t = cols["t_s"]
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(t, cols["floor_accel_mps2"], lw=0.5, label="floor (seat base)")
    axes[0].plot(t, cols["seat_accel_mps2"], lw=0.7, label="seat")
    axes[0].set_ylabel("accel [m/s^2]")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].plot(t, 1e3 * cols["stroke_m"], lw=0.7, label="stroke")
    axes[1].plot(t, 1e3 * (cols["seat_position_m"] - cols["reference_m"]), lw=0.7,
                 label="seat - reference")
    axes[1].set_ylabel("[mm]")
    axes[1].legend(loc="upper right", fontsize=8)
    axes[2].plot(t, cols["force_n"], lw=0.7)
    axes[2].set_ylabel("actuator force [N]")
    axes[3].plot(t, 1e3 * cols["command_m"], lw=0.5, label="command")
    axes[3].plot(t, 1e3 * cols["spool_m"], lw=0.5, label="spool")
    axes[3].set_ylabel("spool [mm]")
    axes[3].set_xlabel("time [s]")
    axes[3].legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _psd(x: np.ndarray, fs: float, segment: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD with a Hann window, 50 % overlap (numpy only)."""
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    n = min(segment, x.size)
    win = np.hanning(n)
    step = n // 2
    scale = fs * np.sum(win**2)
    spectra = [np.abs(np.fft.rfft(win * x[i:i + n])) ** 2
               for i in range(0, x.size - n + 1, step)]
    p = 2.0 * np.mean(spectra, axis=0) / scale
    return np.fft.rfftfreq(n, 1.0 / fs), p


def spectra(cols: dict[str, np.ndarray], path: Path, title: str, settle_s: float = 1.0) -> Path:
    fs = 1.0 / CONTROL_PERIOD_S
    late = cols["t_s"] >= settle_s
    if late.sum() < 256:  # a short run: use all of it
        late = np.ones_like(late)
    f, p_floor = _psd(cols["floor_accel_mps2"][late], fs)
    _, p_seat = _psd(cols["seat_accel_mps2"][late], fs)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    sel = (f >= 0.3) & (f <= 80)
    ax.loglog(f[sel], p_floor[sel], lw=0.8, label="floor (seat base)")
    ax.loglog(f[sel], p_seat[sel], lw=0.8, label="seat")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("acceleration PSD [(m/s^2)^2/Hz]")
    ax.grid(True, which="both", alpha=0.3)
    ax2 = ax.twinx()
    wk = np.array([wk_weighting(float(v)) for v in f[sel]])
    ax2.semilogx(f[sel], wk, "k--", lw=1.0, label="|Wk| (ISO 2631-1)")
    ax2.set_ylabel("|Wk|")
    ax2.set_ylim(0, 1.2)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower left", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
