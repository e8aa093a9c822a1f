import math

import numpy as np
import pytest
import yaml
from conftest import REPO, tiny_config

from avoidcli.formats.world import WorldError, load_world, load_worlds, world_from_dict
from avoidcli.sim.render import pb
from avoidcli.stages import gen_world


def test_gen_world_same_seed_same_bytes(tmp_path):
    cfg = tiny_config(tmp_path)
    a, b = tmp_path / "a", tmp_path / "b"
    gen_world.run(cfg, a, progress=False)
    gen_world.run(cfg, b, progress=False)
    files = sorted(p.name for p in a.iterdir())
    assert files == sorted(p.name for p in b.iterdir())
    assert any(f.endswith(".png") for f in files)
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


def test_other_seed_other_world(tmp_path):
    cfg = tiny_config(tmp_path)
    gen_world.run(cfg, tmp_path / "a", kinds=("test",), count=1, seed=1, prefix="w", progress=False)
    gen_world.run(cfg, tmp_path / "b", kinds=("test",), count=1, seed=2, prefix="w", progress=False)
    assert (tmp_path / "a/w_000.yaml").read_text() != (tmp_path / "b/w_000.yaml").read_text()


def test_repo_ships_train_arenas_and_three_canonical_test_maps_with_pngs():
    worlds = load_worlds(REPO / "worlds")
    kinds = [w.kind for w in worlds]
    assert kinds.count("train") >= 1 and kinds.count("test") == 3
    for w in worlds:
        assert (REPO / "worlds" / f"{w.name}.png").is_file()


def test_committed_worlds_are_what_gen_world_makes(tmp_path):
    # `make worlds` regenerates worlds/: the committed files must be exactly its output.
    from avoidcli.config import Config

    gen_world.run(Config(), tmp_path, kinds=("test",), count=3, seed=200, prefix="canonical", progress=False)
    for i in range(3):
        assert (tmp_path / f"canonical_{i:03d}.yaml").read_bytes() == (
            REPO / "worlds" / f"canonical_{i:03d}.yaml"
        ).read_bytes()


def test_uncrossable_world_is_refused_with_a_fix(tmp_path):
    cfg = tiny_config(
        tmp_path, "gen_world.test.obstacle_density=60", "gen_world.test.min_gap_m=0.0", "gen_world.max_attempts=2"
    )
    with pytest.raises(WorldError, match="not crossable in 2 attempts; lower gen_world.test.obstacle_density"):
        gen_world.run(cfg, tmp_path / "w", kinds=("test",), count=1, progress=False)


def test_generated_worlds_respect_gaps(tmp_path):
    cfg = tiny_config(tmp_path)
    gen_world.run(cfg, tmp_path / "w", kinds=("test",), count=3, progress=False)
    for w in load_worlds(tmp_path / "w"):
        obs = w.obstacles
        for i in range(len(obs)):
            for j in range(i + 1, len(obs)):
                d = math.hypot(obs[i].x_m - obs[j].x_m, obs[i].y_m - obs[j].y_m)
                assert d - obs[i].bounding_radius_m - obs[j].bounding_radius_m >= cfg.gen_world.test.min_gap_m - 1e-9


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda d: d.pop("goal_x_m"), "missing field 'goal_x_m'"),
        (lambda d: d.update(version=9), "version 9 is not one this avoid reads"),
        (lambda d: d["obstacles"][0].update(radius_m=-1), r"'obstacles\[0\].radius_m' must be > 0"),
        (lambda d: d["obstacles"][0].update(shape="cone"), r"'obstacles\[0\].shape' must be 'cylinder' or 'box'"),
        (lambda d: d["arena"].update(ground_rgb=[2, 0, 0]), "'arena.ground_rgb' must be"),
    ],
)
def test_malformed_world_names_the_field(edit, match):
    d = yaml.safe_load((REPO / "worlds" / "canonical_000.yaml").read_text())
    edit(d)
    with pytest.raises(WorldError, match=match):
        world_from_dict(d, "bad.yaml")


def test_grey_level_is_accepted_for_colour():
    d = yaml.safe_load((REPO / "worlds" / "canonical_000.yaml").read_text())
    del d["obstacles"][0]["rgb"]
    d["obstacles"][0]["grey"] = 0.2
    assert world_from_dict(d, "x").obstacles[0].rgb == (0.2, 0.2, 0.2)


def test_clearance_matches_pybullet_closest_points():
    # Our exact 2D distance must agree with PyBullet's own geometry query.
    w = load_world(REPO / "worlds" / "canonical_000.yaml")
    g = w.geometry()
    c = pb.connect(pb.DIRECT)
    try:
        probe_col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.01, physicsClientId=c)
        probe = pb.createMultiBody(0, probe_col, basePosition=[0, 0, 1.0], physicsClientId=c)
        bodies = []
        for o in w.obstacles:
            if o.shape == "cylinder":
                col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=o.radius_m, height=o.height_m, physicsClientId=c)
            else:
                col = pb.createCollisionShape(
                    pb.GEOM_BOX, halfExtents=[o.size_x_m / 2, o.size_y_m / 2, o.height_m / 2], physicsClientId=c
                )
            bodies.append(pb.createMultiBody(0, col, basePosition=[o.x_m, o.y_m, o.height_m / 2], physicsClientId=c))
        rng = np.random.default_rng(0)
        for _ in range(40):
            x, y = rng.uniform(5, 95), rng.uniform(-4.5, 4.5)
            pb.resetBasePositionAndOrientation(probe, [x, y, 1.0], [0, 0, 0, 1], physicsClientId=c)
            d_pb = (
                min(
                    min([p[8] for p in pb.getClosestPoints(probe, b, 50.0, physicsClientId=c)] or [np.inf])
                    for b in bodies
                )
                + 0.01
            )
            d_ours = float(g.signed_distance(np.array(x), np.array(y), walls=False))
            if d_ours > 0:
                assert abs(d_pb - d_ours) < 0.02, (x, y, d_pb, d_ours)
    finally:
        pb.disconnect(c)


def test_committed_train_arenas_are_what_make_worlds_makes(tmp_path):
    # `make worlds` draws the shipped arenas with the plain recipe its PLAIN_ARENA overrides name
    # (the pipeline's default arenas are randomised): the committed files must be its output
    import re

    from avoidcli.config import Config, apply_overrides, from_dict

    make = (REPO / "Makefile").read_text()
    plain = make[make.index("PLAIN_ARENA :=") : make.index("worlds: setup")].replace("\\\n", " ")
    overrides = re.findall(r"--set (\S+)", plain)
    assert len(overrides) == 8
    cfg = from_dict(Config, apply_overrides({}, overrides), "make worlds")
    gen_world.run(cfg, tmp_path, kinds=("train",), count=3, seed=100, prefix="train_arena", progress=False)
    for i in range(3):
        assert (tmp_path / f"train_arena_{i:03d}.yaml").read_bytes() == (
            REPO / "worlds" / f"train_arena_{i:03d}.yaml"
        ).read_bytes()
