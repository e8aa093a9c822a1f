"""formats/header.py: one check of format and version for every versioned file kind."""

import json

import pytest
import torch

from avoidcli.errors import AvoidError
from avoidcli.formats.checkpoint import load_checkpoint
from avoidcli.formats.header import check_header, read_json
from avoidcli.formats.world import WorldError, world_from_dict


def test_another_format_or_an_unknown_version_reads_the_same_everywhere(tmp_path):
    with pytest.raises(AvoidError, match=r"f.json: not an avoid.x file \(its format is 'avoid.y'\); fix it"):
        check_header({"format": "avoid.y", "version": 1}, "avoid.x", 1, tmp_path / "f.json", "fix it")
    with pytest.raises(AvoidError, match=r"avoid.x version 2 is not one this avoid reads \(1\); fix it"):
        check_header({"format": "avoid.x", "version": 2}, "avoid.x", 1, "f", "fix it")
    assert check_header({"format": "avoid.x", "version": 1}, "avoid.x", 1, "f", "") == {
        "format": "avoid.x",
        "version": 1,
    }
    (tmp_path / "m.json").write_text(json.dumps({"format": "avoid.demos", "version": 9}))
    with pytest.raises(AvoidError, match=r"m.json: avoid.demos version 9 is not one this avoid reads \(1\)"):
        read_json(tmp_path / "m.json", "avoid.demos", 1, "record again")
    torch.save({"format": "avoid.checkpoint", "version": 9}, tmp_path / "c.pt")
    with pytest.raises(AvoidError, match=r"c.pt: avoid.checkpoint version 9 is not one this avoid reads \(1\)"):
        load_checkpoint(tmp_path / "c.pt")
    with pytest.raises(WorldError, match=r"w.yaml: avoid.world version 9 is not one this avoid reads \(1, 2, 3\)"):
        world_from_dict({"format": "avoid.world", "version": 9}, "w.yaml")
