"""formats/shards.py: --shard K/N parsing and the checks merge makes before joining shards."""

import json

import pytest

from avoidcli.errors import AvoidError
from avoidcli.formats.shards import collect, parse_shard


def test_shard_parsing():
    assert parse_shard(None) is None and parse_shard("1/4") == (1, 4)
    for bad in ("4/4", "-1/2", "a/b", "1", "0/0"):
        with pytest.raises(AvoidError, match=rf"--shard '{bad}': expected K/N with 0 <= K < N"):
            parse_shard(bad)


def _shard(folder, k, n, run="r1"):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"x.shard-{k}-of-{n}.json").write_text(json.dumps({"shard": [k, n], "run": run}))
    return folder


def test_merge_refuses_missing_doubled_and_foreign_shards(tmp_path):
    a, b = _shard(tmp_path / "a", 0, 2), _shard(tmp_path / "b", 1, 2)
    got = collect([a, b], "x.shard-*-of-*.json", "x", ("run",))
    assert sorted(got) == [0, 1] and got[1][0] == b
    with pytest.raises(AvoidError, match=r"do not cover 0..N-1 exactly once"):
        collect([a], "x.shard-*-of-*.json", "x", ("run",))
    with pytest.raises(AvoidError, match=r"shard 0/2 given twice"):
        collect([a, a, b], "x.shard-*-of-*.json", "x", ("run",))
    c = _shard(tmp_path / "c", 1, 2, run="r2")
    with pytest.raises(AvoidError, match=r"c: shard 1 has another 'run' than shard 0"):
        collect([a, c], "x.shard-*-of-*.json", "x", ("run",))
    with pytest.raises(AvoidError, match=r"empty: no x shard file"):
        collect([tmp_path / "empty"], "x.shard-*-of-*.json", "x", ("run",))
