"""`avoid export --format minari`: a demonstrations folder as a Minari dataset (the extra ``avoidcli[minari]``).

Each avoid episode of N commands becomes a Minari episode of N steps (Minari, like imitation,
holds N+1 observations for N actions: the last is the frame after the last command, rendered
here at the pose that command led to, in the episode's own world and camera)::

    observations   frames: uint8 (N+1, H, W, 3), the camera's RGB (the env's observation space)
                   clips:  uint8 (N+1, T, h, w), what avoid's network sees (--observation clips)
    actions        int64 (N,): the command flown (0 left, 1 right, 2 straight)
    rewards        float32 (N,): the env's reward, metres of progress, -10 on the crashing step
    terminations   bool (N,): True at the last step of a crash or a success
    truncations    bool (N,): True at the last step of a flight cut short (time limit, end of a file)
    infos          teacher_command int64 (N+1,): the label of each observation (the scripted pilot's,
                   or the person's key); -1 at the last, which no command follows
                   controller, is_intervention (N+1,): who flew each tick, from takeover files
                   (episodes v2); the last repeats the one before

The dataset's metadata names the env (``avoid/Avoid-v0``), the demonstrations folder, and per
episode (Minari's ``options``) the avoid episode's file, world, world sha256 and outcome.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

from avoidcli.config import Config, SimConfig, from_dict
from avoidcli.errors import AvoidError
from avoidcli.formats.episode import load_episode, read_manifest
from avoidcli.formats.world import World, load_worlds
from avoidcli.sim.env import CRASH, SUCCESS, Flight, Pose
from avoidcli.sim.observation import ClipBuffer
from avoidcli.sim.render import Renderer

OBSERVATIONS = ("frames", "clips")


def final_frame(world: World, sim: SimConfig, pose: np.ndarray, action: int) -> tuple[np.ndarray, Pose]:
    """The camera's frame after ``action`` from ``pose`` (x_m, y_m, heading_rad), the (N+1)-th observation,
    and the pose it was taken at."""
    if sim.latency_ticks or sim.fog_visibility_m or sim.sensor.active:
        # that frame would need the flight's queued commands, its sensor seed and its last frame
        raise AvoidError(
            "export: episodes recorded with latency, fog or the sensor model (sim.latency_ticks, "
            "sim.fog_visibility_m, sim.sensor) cannot be exported yet; export episodes recorded without them"
        )
    if world.moving:  # that frame would need the tick, to put the moving obstacles where they were
        raise AvoidError(
            f"export: episodes flown among moving obstacles (world '{world.name}') cannot be exported yet; "
            "export episodes of worlds without them"
        )
    flight = Flight(world, sim)
    flight.reset(Pose(float(pose[0]), float(pose[1]), float(pose[2])))
    flight.outcome = "flying"  # a pose on the crash line still moves one tick, as it did when flown
    flight.step(int(action))
    renderer = Renderer(world, sim)
    try:
        return renderer.render(flight.pose), flight.pose
    finally:
        renderer.close()


def progress_rewards(ep: dict, last_pose: Pose) -> np.ndarray:
    """The env's reward of each of an episode's N commands: metres of progress, -10 on a crash's last tick;
    the last from the pose the last command led to (its heading turned before the move)."""
    x = np.append(ep["poses"][:, 0].astype(np.float64), last_pose.x_m)
    rewards = np.diff(x).astype(np.float32)
    if ep["meta"]["outcome"] == CRASH:
        rewards[-1] -= 10.0
    return rewards


def demo_episodes(demos: Path, worlds: str | Path, manifest: dict, progress: bool):
    """(manifest row, episode, its world) of each episode of a demonstrations folder, checked as read."""
    from tqdm import tqdm  # only long loops show progress

    by_sha = {w.sha256: w for w in load_worlds(worlds)}
    for row in tqdm(manifest["episodes"], desc="export", unit="episode", disable=not progress):
        ep = load_episode(demos / row["file"], row["sha256"], demos / "manifest.json")
        world = by_sha.get(ep["meta"]["world_sha256"])
        if world is None:
            raise AvoidError(
                f"{demos / row['file']}: its world {ep['meta']['world']} (sha256 "
                f"{ep['meta']['world_sha256'][:12]}) is not in {worlds}; pass the worlds it was recorded in"
            )
        yield row, ep, world


def episode_buffer(ep: dict, world: World, sim: SimConfig, index: int, observation: str, clip_cfg=None):
    from minari.data_collector import EpisodeBuffer  # the optional extra avoidcli[minari]

    frames, actions, labels, poses = ep["frames"], ep["actions"].astype(np.int64), ep["labels"], ep["poses"]
    n = len(actions)
    if n == 0:
        return None
    last_frame, last_pose = final_frame(world, sim, poses[-1], actions[-1])
    frames = np.concatenate([frames, last_frame[None]])
    if observation == "clips":
        buf = ClipBuffer(clip_cfg.clip_length, tuple(clip_cfg.image_size))
        obs = np.stack([buf.push(f) for f in frames])
    else:
        obs = frames
    outcome = ep["meta"]["outcome"]
    rewards = progress_rewards(ep, last_pose)
    terminations, truncations = np.zeros(n, bool), np.zeros(n, bool)
    if outcome in (CRASH, SUCCESS):
        terminations[-1] = True
    else:
        truncations[-1] = True
    infos = {"teacher_command": np.append(labels.astype(np.int64), -1)}
    for key in ("controller", "is_intervention"):
        if key in ep:
            infos[key] = np.append(ep[key], ep[key][-1])
    meta = ep["meta"]
    return EpisodeBuffer(
        id=index,
        observations=obs,
        actions=actions,
        rewards=list(rewards),
        terminations=list(terminations),
        truncations=list(truncations),
        infos=infos,
        options={
            "avoid_episode": f"episode_{meta['index']:05d}.npz",
            "world": meta["world"],
            "world_sha256": meta["world_sha256"],
            "outcome": outcome,
        },
    )


def run(
    demos: str | Path,
    worlds: str | Path,
    dataset_id: str,
    root: str | Path | None = None,
    observation: str = "frames",
    cfg: Config | None = None,
    progress: bool = True,
) -> dict:
    """Write the demonstrations ``demos`` (worlds in ``worlds``) as the Minari dataset ``dataset_id``."""
    try:
        import minari  # the optional extra avoidcli[minari]
    except ImportError as e:
        raise AvoidError(
            f"export --format minari: needs minari with hdf5 ({e}); pip install 'avoidcli[minari]'"
        ) from None
    demos = Path(demos)
    if observation not in OBSERVATIONS:
        raise AvoidError(f"export --observation {observation!r}: use one of {', '.join(OBSERVATIONS)}")
    if "/" not in dataset_id or not dataset_id.rsplit("-v", 1)[-1].isdigit():
        raise AvoidError(
            f"export --out {dataset_id!r}: a Minari dataset id is namespace/name-vN, e.g. avoid/quick-bc-v0"
        )
    manifest = read_manifest(demos)
    sim = from_dict(SimConfig, manifest["config"]["sim"], f"{demos}: manifest config.sim")
    if root is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    buffers = []
    for _row, ep, world in demo_episodes(demos, worlds, manifest, progress):
        b = episode_buffer(ep, world, sim, len(buffers), observation, (cfg or Config()).preprocess)
        if b is not None:
            buffers.append(b)
    obs_space = gym.spaces.Box(0, 255, buffers[0].observations.shape[1:], np.uint8) if buffers else None
    with warnings.catch_warnings():  # Minari notes that no env spec is given: the description names the env
        warnings.filterwarnings("ignore", message=".*env_spec is None.*")
        warnings.filterwarnings("ignore", message=".*eval_env.*")
        dataset = _create(minari, dataset_id, buffers, obs_space, manifest, demos, observation)
    return {
        "dataset_id": dataset_id,
        "episodes": dataset.total_episodes,
        "steps": dataset.total_steps,
        "path": str(minari.storage.get_dataset_path(dataset_id)),
    }


def _create(minari, dataset_id, buffers, obs_space, manifest, demos, observation):
    return minari.create_dataset_from_buffers(
        dataset_id,
        buffers,
        env=None,
        observation_space=obs_space,
        action_space=gym.spaces.Discrete(3),
        algorithm_name=f"avoid record ({manifest['pilot']} pilot)",
        description=(
            f"avoid demonstrations from {demos} ({len(buffers)} episodes; observations: {observation}); "
            "env avoid/Avoid-v0 (import avoidcli)"
        ),
        data_format="hdf5",
        jpeg_encoding=False,
    )  # frames exactly as recorded, not JPEG-compressed
