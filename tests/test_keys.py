import numpy as np
import pytest
from conftest import REPO

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.formats.keys import KeysError, keys_from_commands, load_keys, parse_keys

EXAMPLE = REPO / "examples" / "keys" / "train_arena_000.keys"

GOOD = """avoid-keys 1
world w sha256:abc
0.000 down left
0.200 down right
0.400 up right
0.600 up left
1.000 end
"""


def test_key_state_per_tick():
    c = parse_keys(GOOD).commands(10.0)
    # left held 0-0.6 (right wins 0.2-0.4 as the latest press), then straight
    assert list(c) == [LEFT, LEFT, RIGHT, RIGHT, LEFT, LEFT, STRAIGHT, STRAIGHT, STRAIGHT, STRAIGHT]


def test_commands_round_trip_through_keys():
    rng = np.random.default_rng(0)
    cmds = np.repeat(rng.integers(0, 3, 40), rng.integers(1, 9, 40)).astype(np.uint8)
    rec = keys_from_commands(cmds, 15.0, "w", "abc")
    again = parse_keys(rec.to_text("a comment"), "x").commands(15.0)
    assert np.array_equal(again, cmds)


@pytest.mark.parametrize(
    "text,match",
    [
        ("avoid-keys 4\n", "line 1: expected the header 'avoid-keys 2'"),
        (
            "avoid-keys 2\nworld w sha256:a\n0.5 takeover\n1 end\n",
            "line 3: 'takeover' events need the header 'avoid-keys 3'",
        ),
        ("avoid-keys 3\nworld w sha256:a\n0.5 takeover\n1 end\n", "takeover and handback events need a 'checkpoint"),
        (
            "avoid-keys 3\nworld w sha256:a\ncheckpoint sha256:ab\n1 end\n",
            "line 3: expected 'checkpoint sha256:<64 hex>",
        ),
        (
            "avoid-keys 3\nworld w sha256:a\n0.5 noise up 3\n1 end\n",
            "line 3: expected '<time_s> noise left|right|straight",
        ),
        ("avoid-keys 3\nworld w sha256:a\n0.5 noise left 0\n1 end\n", "line 3: expected '<time_s> noise"),
        (
            "avoid-keys 2\nworld w sha256:a\nfingerprint sha256:ab ticks x sim sha256:c\n1 end\n",
            "line 3: expected 'fingerprint sha256:<hex> ticks <n>",
        ),
        ("avoid-keys 2\nworld w sha256:a\npilot\n1 end\n", "line 3: expected 'pilot <text>'"),
        ("avoid-keys 1\nworld w sha256:a\n0.5 down up\n1 end\n", "line 3: expected '<time_s> down|up left|right'"),
        ("avoid-keys 1\nworld w sha256:a\n0.5 down left\n0.1 up left\n1 end\n", "line 4: time 0.1 goes backwards"),
        ("avoid-keys 1\nworld w sha256:a\n0.5 down left\n", "missing the final '<time_s> end' line"),
        ("avoid-keys 1\n0.5 down left\n1 end\n", "no 'world <name> sha256:<hex>' line"),
        ("avoid-keys 1\nworld w\n1 end\n", "line 2: expected 'world <name> sha256:<hex>'"),
    ],
)
def test_malformed_keys_name_the_line(text, match):
    with pytest.raises(KeysError, match=match):
        parse_keys(text, "bad.keys")


def test_a_takeover_file_round_trips_and_schedules_control_and_noise_by_tick():
    text = (
        "avoid-keys 3\nworld w sha256:abc\ncheckpoint sha256:" + "a" * 64 + " models/x.pt\n"
        "0.000 down left\n0.200 takeover\n0.266 up left\n0.400 handback\n0.466 noise right 3\n1.000 end\n"
    )
    rec = parse_keys(text, "t.keys")
    assert rec.version == 3 and rec.to_text() == text
    commands, person, injected = rec.schedule(15.0)
    assert commands.tolist()[:5] == [0, 0, 0, 0, 2]  # left held until 0.266 s (tick 4)
    assert np.flatnonzero(person).tolist() == [3, 4, 5]  # from the takeover's tick to the hand-back's
    assert np.flatnonzero(injected >= 0).tolist() == [7, 8, 9] and (injected[7:10] == 1).all()
    plain = keys_from_commands(np.array([0, 0, 2], np.uint8), 15.0, "w", "abc")
    assert plain.version == 2 and plain.schedule(15.0)[1].all()  # no network: the person flies throughout


def test_example_file_parses():
    rec = load_keys(REPO / "examples" / "keys" / "train_arena_000.keys")
    assert rec.world_name == "train_arena_000" and rec.end_s > 5


def test_fingerprint_and_pilot_lines_round_trip_and_version_1_still_loads():
    from avoidcli.formats.keys import KEYS_HEADER

    rec = parse_keys(EXAMPLE.read_text(), "example")
    assert rec.fingerprint and rec.fingerprint_ticks > 0 and rec.sim_sha256
    rec.pilot, rec.synthetic = "alice", "scripted human-like pilot, reaction 300 ms"
    again = parse_keys(rec.to_text(), "again")
    assert (again.pilot, again.synthetic, again.fingerprint, again.sim_sha256) == (
        rec.pilot,
        rec.synthetic,
        rec.fingerprint,
        rec.sim_sha256,
    )
    v1 = "\n".join(ln for ln in EXAMPLE.read_text().splitlines() if not ln.startswith("fingerprint")).replace(
        KEYS_HEADER, "avoid-keys 1"
    )
    assert parse_keys(v1, "v1").fingerprint == ""


def test_keys_from_episode_writes_the_flown_commands_and_says_why_there_is_no_fingerprint(data, tmp_path):
    """`avoid keys-from-episode` (its logic in formats/keys.keys_from_episode): the episode's commands as key
    presses that replay tick for tick; a recorded episode starts off the world's start pose (record's start
    jitter), so its file carries no fingerprint and says why; a missing episode is one line, exit 1."""
    from typer.testing import CliRunner

    from avoidcli.cli import app
    from avoidcli.formats.episode import load_episode

    _, tmp = data
    episode = sorted((tmp / "demos").glob("episode_*.npz"))[0]
    out = tmp_path / "flown.keys"
    r = CliRunner().invoke(app, ["keys-from-episode", str(episode), "--out", str(out), "--worlds", str(tmp / "worlds")])
    assert r.exit_code == 0, r.output
    rec = load_keys(out)
    ep = load_episode(episode)
    assert rec.world_name == ep["meta"]["world"] and rec.world_sha256 == ep["meta"]["world_sha256"]
    assert np.array_equal(rec.commands(15.0)[: len(ep["actions"])], ep["actions"])
    text = out.read_text()
    assert "No fingerprint: the episode did not start at the world's start pose" in text and not rec.fingerprint
    r = CliRunner().invoke(app, ["keys-from-episode", str(tmp_path / "none.npz"), "--out", str(out)])
    assert r.exit_code == 1 and "episode file not found" in r.output and "Traceback" not in r.output
