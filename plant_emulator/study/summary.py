"""Figures over a set of runs: percentiles, the worst case, and what failed (never dropped)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

AGGREGATES = ("max", "p95", "p90", "p75", "p50", "mean")


def aggregate(values: Iterable[float], how: str) -> float:
    """One figure for a set: the worst case ("max"), a high percentile ("p90": 90 % of the
    runs are at or below it; linear interpolation between runs), or the mean. NaN for none."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return math.nan
    if how == "max":
        return float(v.max())
    if how == "mean":
        return float(v.mean())
    if how.startswith("p") and how[1:].isdigit():
        return float(np.percentile(v, float(how[1:])))
    raise ValueError(f"aggregate: one of {AGGREGATES}, got {how!r}")


def stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts and percentiles of the comfort and effort figures over `rows` (ok runs only;
    the failed and lost ones are counted, with their errors' kinds)."""
    ok = [r for r in rows if r["status"] == "ok"]
    out: dict[str, Any] = {
        "runs": len(rows), "ok": len(ok),
        "failed": sum(r["status"] == "failed" for r in rows),
        "lost": sum(r["status"] == "lost" for r in rows),
        "runs_with_endstop_hits": sum(1 for r in ok if r["endstop_hits"] > 0),
        "endstop_hits": int(sum(r["endstop_hits"] for r in ok)),
    }
    for metric in ("seat_percent", "seat_aw_mps2", "seat_vdv"):
        for how in ("p50", "p90", "max"):
            out[f"{metric}_{how}"] = aggregate((r[metric] for r in ok), how)
    out["hydraulic_power_mean_w"] = aggregate((r["hydraulic_power_mean_w"] for r in ok), "mean")
    out["hydraulic_power_max_w"] = aggregate((r["hydraulic_power_mean_w"] for r in ok), "max")
    out["force_peak_max_n"] = aggregate((r["force_peak_n"] for r in ok), "max")
    errors: dict[str, int] = {}
    for r in rows:
        if r["status"] != "ok":
            kind = (r["error"] or "?").split(":", 1)[0]
            errors[kind] = errors.get(kind, 0) + 1
    out["errors"] = errors
    return out


def json_safe(value: Any) -> Any:
    """NaN and infinities as None (JSON has neither), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
