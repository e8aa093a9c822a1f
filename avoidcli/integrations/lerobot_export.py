"""`avoid export --format lerobot`: a demonstrations folder as a LeRobotDataset v3 (LeRobot's own writer).

LeRobot's pip package pins an older torch and Python than avoid's (lerobot 0.4.4: torch < 2.11; later
releases: Python >= 3.12), so the export runs in an environment of its own: ``make compat-lerobot``
(examples/lerobot-constraints.txt) builds it and runs tests/test_lerobot.py there.

Each avoid episode of N commands becomes a LeRobot episode of N frames (LeRobot, like avoid, pairs
each frame with the action taken at it), written through ``LeRobotDataset.create``, ``add_frame``,
``save_episode`` and ``finalize``, at the control rate (15 fps)::

    observation.image            image uint8 (H, W, 3): the camera's RGB, stored losslessly (PNG in the
                                 parquet files; no video, so frames load back byte for byte)
    observation.state            float32 (3,): the drone's pose x_m, y_m, heading_rad
    action                       int64 (1,): the command flown (0 left, 1 right, 2 straight)
    teacher_command              int64 (1,): the label (the scripted pilot's, or the person's key)
    next.reward                  float32 (1,): metres of progress this tick, -10 on the crashing tick
    next.done                    bool (1,): True at the last frame of a crash or a success
    next.success                 bool (1,): True at the last frame of a success
    complementary_info.is_intervention  bool (1,): who flew the tick (takeover files, episodes v2);
                                 False throughout for demonstrations without a controller column
    task                         "fly the corridor to its end without touching an obstacle"

The dataset's ``meta/info.json`` is LeRobot's; the avoid side (demonstrations folder, per episode the
avoid file, world, world sha256 and outcome) goes to ``meta/avoid_episodes.json`` beside it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from avoidcli.config import SimConfig, from_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.episode import read_manifest
from avoidcli.integrations.minari_export import demo_episodes, final_frame, progress_rewards
from avoidcli.sim.env import CRASH, SUCCESS

TASK = "fly the corridor to its end without touching an obstacle"
SIDE_FILE = "meta/avoid_episodes.json"


def features(frame_shape: tuple[int, ...]) -> dict:
    """LeRobot's feature spec of an avoid episode (the module docstring)."""
    flag = {"dtype": "bool", "shape": (1,), "names": None}
    return {
        "observation.image": {"dtype": "image", "shape": tuple(frame_shape), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (3,), "names": ["x_m", "y_m", "heading_rad"]},
        "action": {"dtype": "int64", "shape": (1,), "names": ["command"]},
        "teacher_command": {"dtype": "int64", "shape": (1,), "names": ["command"]},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": flag,
        "next.success": flag,
        "complementary_info.is_intervention": flag,
    }


def run(
    demos: str | Path, worlds: str | Path, repo_id: str, root: str | Path | None = None, progress: bool = True
) -> dict:
    """Write the demonstrations ``demos`` (worlds in ``worlds``) as the LeRobotDataset ``repo_id``
    under ``root`` (default: LeRobot's home, HF_LEROBOT_HOME/repo_id)."""
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset  # the optional compat environment
    except ImportError as e:
        raise AvoidError(
            f"export --format lerobot: needs lerobot ({e}); run `make compat-lerobot`, "
            "whose environment has it (examples/lerobot-constraints.txt)"
        ) from None
    if repo_id.count("/") != 1:
        raise AvoidError(f"export --out {repo_id!r}: a LeRobot repo id is user/name, e.g. avoid/quick-bc")
    demos = Path(demos)
    manifest = read_manifest(demos)
    sim = from_dict(SimConfig, manifest["config"]["sim"], f"{demos}: manifest config.sim")
    target = Path(root) / repo_id if root is not None else None
    if target is not None and target.exists():
        raise AvoidError(f"{target}: already exists; LeRobot writes a new dataset folder, pass another --root or --out")
    dataset = None
    side = []
    for row, ep, world in demo_episodes(demos, worlds, manifest, progress):
        n = len(ep["actions"])
        if n == 0:
            continue
        if dataset is None:
            dataset = LeRobotDataset.create(
                repo_id,
                fps=int(round(sim.control_hz)),
                root=target,
                features=features(ep["frames"].shape[1:]),
                robot_type="avoid_drone",
                use_videos=False,
            )  # lossless frames, no video codec to install
        _add_frames(dataset, ep, world, sim)
        dataset.save_episode()
        meta = ep["meta"]
        side.append(
            {
                "episode_index": len(side),
                "avoid_episode": row["file"],
                "world": meta["world"],
                "world_sha256": meta["world_sha256"],
                "outcome": meta["outcome"],
            }
        )
    if dataset is None:
        raise AvoidError(f"{demos}: no episode with a command to export")
    dataset.finalize()
    _write_side_file(Path(dataset.root) / SIDE_FILE, demos, manifest["pilot"], side)
    return {
        "repo_id": repo_id,
        "episodes": dataset.meta.total_episodes,
        "frames": dataset.meta.total_frames,
        "path": str(dataset.root),
    }


def _add_frames(dataset, ep: dict, world, sim: SimConfig) -> None:
    """One episode's frames into the dataset: each with its action, the teacher's command, the progress
    reward, and the done, success and intervention flags."""
    n = len(ep["actions"])
    _, last_pose = final_frame(world, sim, ep["poses"][-1], ep["actions"][-1])
    rewards = progress_rewards(ep, last_pose)
    outcome = ep["meta"]["outcome"]
    intervention = ep.get("is_intervention", np.zeros(n, bool))
    for t in range(n):
        last = t == n - 1
        dataset.add_frame(
            {
                "observation.image": ep["frames"][t],
                "observation.state": ep["poses"][t].astype(np.float32),
                "action": np.array([ep["actions"][t]], np.int64),
                "teacher_command": np.array([ep["labels"][t]], np.int64),
                "next.reward": np.array([rewards[t]], np.float32),
                "next.done": np.array([last and outcome in (CRASH, SUCCESS)]),
                "next.success": np.array([last and outcome == SUCCESS]),
                "complementary_info.is_intervention": np.array([bool(intervention[t])]),
                "task": TASK,
            }
        )


def _write_side_file(side_path: Path, demos: Path, pilot: str, side: list[dict]) -> None:
    """Which avoid episode each dataset episode is (LeRobot keeps no such field), written atomically."""
    tmp = side_path.with_suffix(".json.tmp")
    body = {"format": "avoid.lerobot-episodes", "version": 1, "demos": str(demos), "pilot": pilot, "episodes": side}
    tmp.write_text(json.dumps(body, indent=1))
    os.replace(tmp, side_path)
