"""Success rates: the Wilson interval, and the one way avoid writes a rate with its interval."""

from __future__ import annotations

import math

import numpy as np


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval for k successes in n trials."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def format_rate(successes: int, trials: int, digits: int = 0) -> str:
    """'k/n (p%, 95% CI lo-hi%)': how every table and report of avoid writes a success rate."""
    lo, hi = wilson_interval(successes, trials)
    p = successes / trials if trials else 0.0
    return f"{successes}/{trials} ({100 * p:.{digits}f}%, 95% CI {100 * lo:.{digits}f}-{100 * hi:.{digits}f}%)"


def format_group(group: dict | None, digits: int = 0) -> str:
    """A success group of eval's summary ({successes, worlds, ...}) as ``format_rate`` writes it; '-' for none."""
    return format_rate(group["successes"], group["worlds"], digits) if group else "-"


def summarise(rows: list[dict], policies: tuple[str, ...]) -> dict:
    """Per policy, the group stats of all rows, the canonical maps' and the unseen worlds' (where any)."""
    out = {}
    for policy in policies:
        for group, keep in (
            ("all", lambda r: True),
            ("canonical", lambda r: r["canonical"]),
            ("unseen", lambda r: not r["canonical"]),
        ):
            rs = [r for r in rows if r["policy"] == policy and keep(r)]
            if rs:
                out.setdefault(policy, {})[group] = group_stats(rs)
    return out


def group_stats(rs: list[dict]) -> dict:
    """Success with its Wilson interval, crashes, mean progress and clearance over results rows ``rs`` (not empty)."""
    k = sum(r["success"] for r in rs)
    lo, hi = wilson_interval(k, len(rs))
    return {
        "worlds": len(rs),
        "successes": k,
        "success_rate": k / len(rs),
        "ci95": [lo, hi],
        "crashes": sum(r["outcome"] == "crash" for r in rs),
        "mean_progress_frac": float(np.mean([r["progress_frac"] for r in rs])),
        # how far the crashed flights got along the map, in metres (None without crashes)
        "mean_crash_progress_m": (
            float(np.mean([r["progress_m"] for r in rs if r["outcome"] == "crash"]))
            if any(r["outcome"] == "crash" for r in rs)
            else None
        ),
        "mean_min_clearance_m": float(np.mean([r["min_clearance_m"] for r in rs])),
    }
