"""Shards of one run (``--shard K/N``), for any scheduler to split record or eval across machines."""

from __future__ import annotations

from pathlib import Path

from avoidcli.errors import AvoidError
from avoidcli.util.fileio import loads_json, read_text


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """'K/N' (0 <= K < N) -> (K, N); None stays None."""
    if not text:
        return None
    try:
        k, n = (int(v) for v in text.split("/"))
        if not 0 <= k < n:
            raise ValueError
    except ValueError:
        raise AvoidError(f"--shard '{text}': expected K/N with 0 <= K < N, e.g. --shard 0/4") from None
    return k, n


def collect(
    shard_dirs: list[str | Path], pattern: str, what: str, keys: tuple[str, ...]
) -> dict[int, tuple[Path, dict]]:
    """The shard files matching ``pattern`` in ``shard_dirs``, by shard index: every shard of one
    run exactly once, all agreeing with shard 0 on ``keys`` (else a one-line error)."""
    shards: dict[int, tuple[Path, dict]] = {}
    for d in map(Path, shard_dirs):
        found = sorted(d.glob(pattern))
        if not found:
            raise AvoidError(f"{d}: no {what} shard file ({pattern}); run it with --shard K/N into this folder")
        for f in found:
            try:
                text = read_text(f, f"{what} shard file")
                m = loads_json(text, f)
                k, n = m["shard"]
            except (ValueError, KeyError, TypeError):
                raise AvoidError(
                    f"{f}: not a readable {what} shard file (JSON with 'shard': [K, N]); "
                    f"rerun '{what} --shard' into {d}"
                ) from None
            if k in shards:
                raise AvoidError(f"{f}: shard {k}/{n} given twice; pass each shard folder once")
            shards[k] = (d, m)
    ns = {m["shard"][1] for _, m in shards.values()}
    if len(ns) != 1 or set(shards) != set(range(next(iter(ns)))):
        raise AvoidError(
            f"merge: {what} shards {sorted(shards)} of {sorted(ns)} do not cover 0..N-1 exactly once; "
            f"pass every shard folder"
        )
    first = shards[0][1]
    for k, (d, m) in shards.items():
        for key in keys:
            if m[key] != first[key]:
                raise AvoidError(f"{d}: shard {k} has another '{key}' than shard 0; shards must come from one run")
    return shards
