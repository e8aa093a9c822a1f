"""Episode files (avoid.episode) and the demonstrations manifest (avoid.demos): their formats, and
their checked readers. Written by `avoid record` (avoidcli/stages/record.py; each episode file by
avoidcli/flights/episode_flight.py)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from avoidcli.errors import AvoidError
from avoidcli.formats.header import check_header, read_stage_output
from avoidcli.util.fileio import failure_kind, loads_json, sha256_bytes
from avoidcli.util.paths import MANIFEST

EPISODE_FORMAT = "avoid.episode"


EPISODE_VERSION = 2  # 2 adds depth_scan_m, controller, is_intervention, labelled; version 1 files still load
EPISODE_READS = (1, 2)


DEMOS_FORMAT = "avoid.demos"


DEMOS_VERSION = 1


ENDED = "ended"  # a keystroke replay that reached the end of its recording


def _checked_meta(z, path: Path) -> dict:
    try:
        meta = loads_json(str(z["meta"]), path)
    except Exception as e:
        raise AvoidError(
            f"{path}: not a readable episode file (its meta: {failure_kind(e)}); delete it and record again"
        ) from e
    return check_header(meta, EPISODE_FORMAT, EPISODE_READS, path, "record it again with this avoid")


def read_episode_meta(path: str | Path) -> dict:
    """The meta of an episode file, checked for format and version."""
    path = Path(path)
    try:
        with np.load(path) as z:
            return _checked_meta(z, path)
    except AvoidError:
        raise
    except Exception as e:  # a torn or foreign file: numpy and zipfile raise many kinds; --debug shows which
        raise AvoidError(f"{path}: not a readable episode file: {failure_kind(e)}; delete it and record again") from e


def load_episode(
    path: str | Path, expect_sha256: str | None = None, listed_in: str | Path = ""
) -> dict[str, np.ndarray]:
    """An episode file's arrays and meta. With ``expect_sha256`` (from the demos manifest
    ``listed_in``), the bytes are checked first: one read serves the check and the arrays."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise AvoidError(f"{path}: episode file {failure_kind(e)}; check the path and its permissions") from e
    if expect_sha256 and sha256_bytes(data) != expect_sha256:
        raise AvoidError(
            f"{path}: does not match its entry in {listed_in} (sha256); the file is truncated, corrupted "
            f"or swapped: delete it and rerun 'avoid record --out {path.parent}' (finished episodes are reused)"
        )
    try:
        with np.load(io.BytesIO(data)) as z:
            meta = _checked_meta(z, path)
            out = {k: z[k] for k in ("frames", "labels", "actions", "poses", "clearance_m", "t_s")}
            for k in ("depth_scan_m", "controller", "is_intervention", "labelled"):  # version 2
                if k in z.files:
                    out[k] = z[k]
            for k in ("flow_scan_px", "attitude"):  # with record.flow_scan, under quadrotor dynamics only
                if k in z.files:
                    out[k] = z[k]
    except AvoidError:
        raise
    except Exception as e:  # a torn or foreign file: numpy and zipfile raise many kinds; --debug shows which
        raise AvoidError(f"{path}: not a readable episode file: {failure_kind(e)}; delete it and record again") from e
    out["meta"] = meta
    return out


def read_manifest(demos_dir: str | Path) -> dict:
    """A finished demonstrations folder's manifest (avoid.demos), checked."""
    return read_stage_output(
        demos_dir,
        MANIFEST,
        DEMOS_FORMAT,
        DEMOS_VERSION,
        "demonstrations",
        "avoid record",
        f"rerun 'avoid record --out {demos_dir}' (finished episodes are reused)",
    )
