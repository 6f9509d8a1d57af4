"""The studies' figures (PNG, matplotlib Agg): robustness histograms, the Pareto front of a
tuning study, its parameter importances."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from plant_emulator.study.summary import aggregate

_LABELS = {"seat_percent": "SEAT % (Wk a_w seat / floor)", "seat_aw_mps2": "seat a_w [m/s^2]",
           "seat_vdv": "seat VDV [m/s^1.75]", "hydraulic_power_mean_w": "mean hydraulic power [W]"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def histogram(groups: dict[str, list[dict[str, Any]]], metric: str, path: Path,
              title: str) -> None:
    """One histogram of `metric` per group (ok runs), its p50/p90 marked; the legend counts the
    runs that failed or hit an end-stop, which the bars cannot show."""
    plt = _plt()
    import numpy as np

    fig, ax = plt.subplots(figsize=(8, 4.5))
    values_all = [r[metric] for rows in groups.values() for r in rows if r["status"] == "ok"]
    if values_all:
        lo, hi = min(values_all), max(values_all)
        bins = np.linspace(lo, hi if hi > lo else lo + 1.0, 30)
    else:
        bins = np.linspace(0.0, 1.0, 30)
    for i, (name, rows) in enumerate(groups.items()):
        ok = [r[metric] for r in rows if r["status"] == "ok"]
        bad = len(rows) - len(ok)
        hits = sum(1 for r in rows if r["status"] == "ok" and r["endstop_hits"] > 0)
        color = f"C{i}"
        label = (f"{name}: {len(ok)} runs, p90 {aggregate(ok, 'p90'):.3g}"
                 + (f", {hits} with end-stop hits" if hits else "")
                 + (f", {bad} failed/lost" if bad else ""))
        ax.hist(ok, bins=bins, alpha=0.5, color=color, label=label)
        for how, style in (("p50", ":"), ("p90", "--")):
            value = aggregate(ok, how)
            if math.isfinite(value):
                ax.axvline(value, color=color, ls=style, lw=1)
    ax.set_xlabel(_LABELS.get(metric, metric) + "   (dotted: p50, dashed: p90)")
    ax.set_ylabel("runs")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def pareto_figure(points: list[dict[str, Any]], front: list[int], chosen: int | None,
                  path: Path, comfort_label: str) -> None:
    """Every trial's comfort against its hydraulic power (feasible: filled, infeasible: open),
    the feasible Pareto front joined, the chosen trial ringed."""
    plt = _plt()

    fig, ax = plt.subplots(figsize=(7, 5))
    feasible = [p for p in points if p["feasible"]]
    infeasible = [p for p in points if not p["feasible"]]
    ax.scatter([p["power_w"] for p in feasible], [p["comfort"] for p in feasible], s=18,
               color="C0", label=f"feasible ({len(feasible)})")
    ax.scatter([p["power_w"] for p in infeasible], [p["comfort"] for p in infeasible], s=18,
               facecolors="none", edgecolors="C3", label=f"infeasible ({len(infeasible)})")
    on_front = sorted((p for p in points if p["trial"] in front), key=lambda p: p["power_w"])
    if on_front:
        ax.plot([p["power_w"] for p in on_front], [p["comfort"] for p in on_front], "-o",
                color="C1", ms=4, label=f"Pareto front ({len(on_front)})")
    for p in points:
        if p["trial"] == chosen:
            ax.scatter([p["power_w"]], [p["comfort"]], s=160, facecolors="none",
                       edgecolors="k", lw=1.5, label=f"chosen: trial {chosen}")
    ax.set_xlabel("mean hydraulic power over the set [W]")
    ax.set_ylabel(comfort_label)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def importance_figure(importances: dict[str, float], path: Path, title: str) -> None:
    """Horizontal bars, most important on top."""
    plt = _plt()

    items = sorted(importances.items(), key=lambda kv: kv[1])
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(items) + 1.5))
    ax.barh([k for k, _ in items], [v for _, v in items], color="C2")
    ax.set_xlabel("importance (Optuna PED-ANOVA, sums to 1)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
