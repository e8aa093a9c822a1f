"""avoid export --format minari: the demonstrations load back in Minari frame for frame."""

import numpy as np
import pytest

from avoidcli.formats.episode import load_episode, read_manifest
from avoidcli.formats.world import load_worlds
from avoidcli.sim.env import AvoidEnv

minari = pytest.importorskip("minari")


def test_a_minari_export_loads_back_and_matches_the_demos(data, tmp_path, monkeypatch):
    from avoidcli.config import SimConfig, from_dict
    from avoidcli.integrations import minari_export

    cfg, tmp = data
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    r = minari_export.run(tmp / "demos", tmp / "worlds", "avoid/tiny-v0", progress=False)
    manifest = read_manifest(tmp / "demos")
    dataset = minari.load_dataset("avoid/tiny-v0")
    assert r["episodes"] == dataset.total_episodes == len(manifest["episodes"])
    sim = from_dict(SimConfig, manifest["config"]["sim"])
    worlds = {w.sha256: w for w in load_worlds(tmp / "worlds")}
    for row, ep in zip(manifest["episodes"], dataset.iterate_episodes()):
        demo = load_episode(tmp / "demos" / row["file"])
        n = len(demo["actions"])
        # N commands, N+1 observations: the first N are the recorded frames, byte for byte
        assert ep.actions.shape == (n,) and ep.observations.shape == (n + 1, *demo["frames"].shape[1:])
        assert np.array_equal(ep.observations[:-1], demo["frames"]) and np.array_equal(ep.actions, demo["actions"])
        assert (
            np.array_equal(ep.infos["teacher_command"][:-1], demo["labels"]) and ep.infos["teacher_command"][-1] == -1
        )
        # the episode's boundary: only its last step ends it, as its outcome says
        assert not ep.terminations[:-1].any() and not ep.truncations[:-1].any()
        assert ep.terminations[-1] == (demo["meta"]["outcome"] in ("crash", "success"))
        assert ep.truncations[-1] == (not ep.terminations[-1])
        # the last observation is the frame the last command led to: fly the commands again from the start
        world = worlds[demo["meta"]["world_sha256"]]
        env = AvoidEnv(world, sim)
        x, y, h = demo["poses"][0]
        obs, _ = env.reset(options={"start": (float(x), float(y), float(np.degrees(h)))})
        for a in demo["actions"]:
            obs = env.step(int(a))[0]
        env.close()
        assert np.mean(obs == ep.observations[-1]) > 0.99
        assert (
            abs(float(np.sum(ep.rewards)) - (float(demo["poses"][-1][0]) - float(x))) < 0.2 + 10 * ep.terminations[-1]
        )
