"""imitation's BC and DAgger on avoid's environment, with avoid's scripted pilot as the expert.

Run by ``make compat-imitation``, which builds the environment imitation 1.0.1 needs (gymnasium
0.29.1, Stable-Baselines3 2.2.1) beside avoid and runs this script; it exits non-zero if a step
fails or the expert does not cross its own training arenas. What it does, in imitation's own API:

1. expert demonstrations: ``rollout.rollout`` of ``ScriptedExpertPolicy`` (avoid's scripted pilot as
   an SB3 policy, answering from each sub-env's own state) on gen-world's train arenas, observed
   through ``NetworkView`` (the clips avoid's network sees: 8 grey frames of 32x32);
2. ``bc.BC`` trained on them;
3. ``SimpleDAggerTrainer`` with the same expert, from the BC policy;
4. both networks flown on the quick run's unseen maps (gen-world's test corridors 0..N-1, the
   worlds ``make demo`` flies), success with its 95% Wilson interval, beside avoid's own variants
   where runs/quick/report.json exists.

    python examples/imitation_bc_dagger.py --arenas 8 --dagger-steps 3000 --maps 20
"""

from __future__ import annotations

import argparse
import json
import tempfile
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
from imitation.algorithms import bc
from imitation.algorithms.dagger import SimpleDAggerTrainer
from imitation.data import rollout
from stable_baselines3.common.env_util import make_vec_env

import avoidcli  # noqa: F401  (registers avoid/Avoid-v0)
from avoidcli.integrations.sb3 import ScriptedExpertPolicy
from avoidcli.sim.wrappers import NetworkView
from avoidcli.util.stats import format_rate

ENV_ID = "avoidcli:avoid/Avoid-v0"  # worker processes started afresh import avoidcli, which registers it
VIEW = {"clip_length": 8, "image_size": (32, 32)}


def fly(policy, maps: int) -> tuple[int, int]:
    """Successes of ``policy`` on gen-world's test corridors 0..maps-1 (the quick run's unseen maps)."""
    env = NetworkView(gym.make(ENV_ID, kind="test"), **VIEW)
    crossed = 0
    for index in range(maps):
        obs, _ = env.reset(seed=index)
        done = False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
            done = terminated or truncated
        crossed += bool(info["is_success"])
    env.close()
    return crossed, maps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arenas", type=int, default=8, help="expert episodes on train arenas (demonstrations)")
    ap.add_argument("--bc-epochs", type=int, default=4)
    ap.add_argument("--dagger-steps", type=int, default=3000, help="SimpleDAggerTrainer total_timesteps")
    ap.add_argument("--maps", type=int, default=20, help="unseen test corridors to fly each network on")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    # gymnasium 0.29 notes each time SB3 2.2 reaches expert_command through the wrappers (1.x asks get_wrapper_attr)
    warnings.filterwarnings("ignore", message=".*to get variables from other wrappers is deprecated.*")
    rng = np.random.default_rng(args.seed)

    venv = make_vec_env(
        ENV_ID,
        n_envs=2,
        seed=args.seed,
        wrapper_class=NetworkView,
        wrapper_kwargs=VIEW,
        env_kwargs={"kind": "train", "start_jitter": (2.0, 30.0)},
    )
    expert = ScriptedExpertPolicy(venv)
    trajectories = rollout.rollout(
        expert, venv, rollout.make_sample_until(min_episodes=args.arenas), rng=rng, unwrap=False, exclude_infos=False
    )
    stats = rollout.rollout_stats(trajectories)
    crossed = sum(bool(t.infos[-1]["is_success"]) for t in trajectories)
    print(
        f"expert demonstrations: {len(trajectories)} episodes, {sum(len(t) for t in trajectories)} transitions, "
        f"{crossed} crossed, mean return {stats['return_mean']:.1f}"
    )
    if crossed < len(trajectories):
        print("the scripted pilot failed its own arenas: something is wrong with the environment")
        return 1

    trainer = bc.BC(
        observation_space=venv.observation_space,
        action_space=venv.action_space,
        demonstrations=rollout.flatten_trajectories(trajectories),
        rng=rng,
    )
    trainer.train(n_epochs=args.bc_epochs)
    bc_result = fly(trainer.policy, args.maps)
    print(f"imitation BC: {format_rate(*bc_result)} of the unseen maps")

    with tempfile.TemporaryDirectory() as scratch:
        dagger = SimpleDAggerTrainer(
            venv=venv, scratch_dir=scratch, expert_policy=expert, bc_trainer=trainer, rng=rng, expert_trajs=trajectories
        )
        dagger.train(
            total_timesteps=args.dagger_steps,
            rollout_round_min_episodes=2,
            bc_train_kwargs={"n_epochs": args.bc_epochs},
        )
    dagger_result = fly(dagger.policy, args.maps)
    print(f"imitation DAgger ({dagger.round_num} rounds): {format_rate(*dagger_result)} of the unseen maps")
    venv.close()

    report = Path("runs/quick/report.json")
    print("\n| policy | unseen maps crossed |\n|---|---|")
    print(f"| imitation BC (MLP on NetworkView clips) | {format_rate(*bc_result)} |")
    print(f"| imitation DAgger | {format_rate(*dagger_result)} |")
    if report.is_file():
        for row in json.loads(report.read_text())["rows"]:
            g = row["unseen"]
            print(f"| avoid {row['variant']} | {format_rate(g['successes'], g['worlds'])} |")
    else:
        print("| avoid's own variants | run `make demo` for runs/quick/report.json |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
