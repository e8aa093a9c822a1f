"""util/plots.py: top-down pictures of worlds and flown paths, written atomically."""

import cv2
import numpy as np
from conftest import REPO

from avoidcli.formats.world import load_world
from avoidcli.util.fileio import sha256_file
from avoidcli.util.plots import topdown, trajectories_figure, write_png


def test_a_world_from_above_and_the_paths_flown_over_it(tmp_path):
    world = load_world(REPO / "worlds" / "canonical_000.yaml")
    img, to_px = topdown(world, px_per_m=6.0)
    h, w = img.shape[:2]
    assert img.dtype == np.uint8 and w > h > 0  # a long corridor, drawn lengthwise
    px, py = to_px(np.array([world.start_x_m]), np.array([world.start_y_m]))
    assert 0 <= px[0] < w and 0 <= py[0] < h  # the start lies on the picture
    straight = np.array([[world.start_x_m + t, 0.0] for t in range(0, 30)], np.float32)
    fig = trajectories_figure(world, [("straight", straight, True)])
    assert fig.shape[0] > h and (fig != trajectories_figure(world, [])).any()  # the path changes the picture
    sha = write_png(tmp_path / "f.png", fig)
    assert sha == sha256_file(tmp_path / "f.png") and cv2.imread(str(tmp_path / "f.png")).shape == fig.shape
    assert not list(tmp_path.glob(".*.tmp"))
