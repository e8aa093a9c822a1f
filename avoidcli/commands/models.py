"""Data and models: shipping, ensembling and exporting networks, exporting demonstrations, and the run manifest."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from avoidcli.commands.common import (
    ConfigOpt,
    ProgressOpt,
    SetOpt,
    command_in,
    config_from,
    console,
    err_console,
    fail,
    table,
)

PANEL = "Data and models"
command = command_in(PANEL)


@command(
    "ship",
    "avoid ship runs/quick/dagger2/train/checkpoint.pt --to models/my_dagger2.pt",
)
def ship_cmd(
    checkpoint: Path = typer.Argument(..., help="A trained checkpoint."),
    to: Path = typer.Option(..., "--to", help="Where to ship it (models/NAME.pt); models/manifest.json lists it."),
) -> None:
    """Ship a checkpoint without its optimiser state, with its weights digest, listed in its folder's manifest."""
    from avoidcli.formats import shipping  # the command's stage (and its torch) loads only when it runs

    if not checkpoint.is_file():
        fail(f"{checkpoint}: checkpoint not found; pass the train/checkpoint.pt of a finished run")
    sha = shipping.ship_checkpoint(checkpoint, to)
    console.print(f"shipped {checkpoint} -> {to} (sha256 {sha[:16]}...), listed in {to.parent / 'manifest.json'}")


@command(
    "ensemble",
    "avoid ensemble models/quick_dagger4.pt models/paper_3dcnn.pt --out runs/ensemble.json",
    "avoid eval --checkpoint runs/ensemble.json --worlds worlds",
)
def ensemble_cmd(
    members: List[Path] = typer.Argument(..., help="Two or more checkpoints that see the same clips."),
    out: Path = typer.Option(..., "--out", "-o", help="The ensemble file to write (avoid.ensemble v1, .json)."),
) -> None:
    """An ensemble file: eval and suite fly its members as one policy (softmax averaged each tick)."""
    from avoidcli.learn import policies  # the command's stage (and its torch) loads only when it runs

    if out.suffix != ".json":
        fail(f"{out}: an ensemble file ends in .json (eval and suite tell it from a checkpoint by that)")
    missing = [m for m in members if not m.is_file()]
    if missing:
        fail(f"{missing[0]}: checkpoint not found; pass two or more trained checkpoints")
    policies.write_ensemble(members, out)
    policy = policies.EnsemblePolicy(out)  # checked as eval will check it
    console.print(
        f"ensemble of {len(policy.members)} checkpoints ({policy.clip_length} frames of "
        f"{policy.image_size[0]}x{policy.image_size[1]}) -> {out}"
    )


@command(
    "export",
    "avoid export runs/quick/bc/demos --worlds runs/quick/worlds --out avoid/quick-bc-v0        # into "
    "~/.minari/datasets",
    "avoid export runs/quick/bc/demos --worlds runs/quick/worlds --out avoid/quick-bc-v0 --root datasets "
    "--observation clips",
    "python -c \"import minari; print(minari.load_dataset('avoid/quick-bc-v0'))\"",
    "avoid export runs/quick/bc/demos --worlds runs/quick/worlds --format lerobot --out avoid/quick-bc --root datasets",
)
def export_cmd(
    demos: Path = typer.Argument(..., help="A demonstrations folder of avoid record."),
    worlds: Path = typer.Option(..., "--worlds", "-w", help="The worlds it was recorded in."),
    out: str = typer.Option(
        ...,
        "--out",
        "-o",
        help="The dataset id: minari namespace/name-vN (e.g. avoid/quick-bc-v0), "
        "lerobot user/name (e.g. avoid/quick-bc).",
    ),
    fmt: str = typer.Option(
        "minari",
        "--format",
        "-f",
        help="minari (needs avoidcli[minari]) or lerobot (needs the environment of make compat-lerobot).",
    ),
    root: Optional[Path] = typer.Option(
        None,
        "--root",
        help="The datasets folder (default: MINARI_DATASETS_PATH or ~/.minari/datasets; LeRobot's HF_LEROBOT_HOME).",
    ),
    observation: str = typer.Option(
        "frames",
        "--observation",
        help="minari: frames (the camera's RGB) or clips (what the network sees); lerobot writes frames.",
    ),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    progress: bool = ProgressOpt,
) -> None:
    """Demonstrations as a dataset of the field's format. Minari: N+1 observations for N commands, rewards,
    terminations and truncations, the teacher's command and intervention flags in infos. LeRobot: a
    LeRobotDataset v3 of N frames, each with its action, reward, done and success flags."""
    from avoidcli.integrations import (
        lerobot_export,
        minari_export,
    )

    if fmt not in ("minari", "lerobot"):
        fail(f"export --format {fmt!r}: use minari or lerobot")
    if not demos.is_dir():
        fail(f"{demos}: demonstrations folder not found; pass a folder avoid record wrote")
    if fmt == "lerobot":
        if observation != "frames":
            fail(f"export --observation {observation!r}: the lerobot export writes frames (LeRobot stacks its own)")
        r = lerobot_export.run(demos, worlds, out, root, progress)
        console.print(f"lerobot dataset {r['repo_id']}: {r['episodes']} episodes, {r['frames']} frames -> {r['path']}")
        return
    cfg = config_from(config, set_)
    r = minari_export.run(demos, worlds, out, root, observation, cfg, progress)
    console.print(f"minari dataset {r['dataset_id']}: {r['episodes']} episodes, {r['steps']} steps -> {r['path']}")


@command(
    "export-policy",
    "avoid export-policy models/quick_dagger4.pt --out quick.onnx                   # ONNX, for onnxruntime",
    "avoid export-policy models/quick_dagger4.pt --format torchscript --out quick.ts",
    "avoid eval --checkpoint quick.onnx --worlds worlds                                        # fly the exported file",
)
def export_policy_cmd(
    checkpoint: Path = typer.Argument(..., help="The checkpoint to export (a .pt of avoid train)."),
    out: Path = typer.Option(..., "--out", "-o", help="The policy file: .onnx or .ts."),
    fmt: str = typer.Option("onnx", "--format", "-f", help="onnx (needs avoidcli[onnx]) or torchscript."),
) -> None:
    """A checkpoint as a file that flies without avoid: uint8 clips in, logits out, its layout,
    normalisation and class names in its metadata (format in avoidcli/learn/export.py)."""
    from avoidcli.learn import export  # the command's stage (and its torch) loads only when it runs

    if not checkpoint.is_file():
        fail(f"{checkpoint}: checkpoint not found; pass a .pt written by avoid train")
    meta = export.export_policy(checkpoint, out, fmt)
    inp = meta["input"]
    console.print(
        f"{fmt} policy -> {out}: input {inp['name']} {inp['dtype']} {tuple(inp['shape'])}, output logits "
        f"over {', '.join(meta['output']['class_names'])}; normalisation inside the graph "
        f"(mean {meta['normalisation']['mean']:.2f}, std {meta['normalisation']['std']:.2f})"
    )
    if fmt == "torchscript":
        console.print("note: PyTorch deprecates TorchScript; ONNX (--format onnx) is the format that lasts")


@command(
    "manifest",
    "avoid manifest runs/quick                          # write runs/quick/run-manifest.json",
    "avoid manifest runs/quick --check                  # has any file changed since it was written?",
    "avoid manifest runs/quick --compare runs/quick-kernels  # after make machines: the same run, other kernels?",
)
def manifest_cmd(
    run_dir: Path = typer.Argument(..., help="A run folder (or, with --compare, a run-manifest.json)."),
    compare: Optional[Path] = typer.Option(None, "--compare", help="Another run folder or run-manifest.json."),
    check: bool = typer.Option(False, "--check", help="Compare the folder with the manifest it holds."),
    progress: bool = ProgressOpt,
) -> None:
    """Content hashes of every artifact of a run (wall times and paths left out), and comparisons.

    Exits 1 and names the first differing artifact when --compare or --check finds a difference."""
    from avoidcli.experiments import manifest

    if compare is not None or check:
        result = manifest.compare(run_dir, compare) if compare is not None else manifest.check(run_dir)
        what = (
            f"{run_dir} against {compare}" if compare is not None else f"{run_dir} against its {manifest.RUN_MANIFEST}"
        )
        if result["same"]:
            console.print(f"same: {result['compared']} artifacts, {what}", highlight=False)
            return
        for d in result["differences"][:10]:
            err_console.print(f"  {d['artifact']}: {d['what']}", highlight=False, soft_wrap=True)
        first = result["differences"][0]
        fail(
            f"{len(result['differences'])} of {result['compared']} artifacts differ ({what}); the first: "
            f"{first['artifact']} ({first['what']})"
        )
    path, written = manifest.write(run_dir, progress=progress)
    kinds: dict[str, list[int]] = {}
    for a in written["artifacts"].values():
        row = kinds.setdefault(a["kind"], [0, 0])
        row[0] += 1
        row[1] += a["bytes"]
    table(f"wrote {path}", ["kind", "artifacts", "MB"], [[k, n, b / 1e6] for k, (n, b) in sorted(kinds.items())])
    console.print(
        f"run digest {manifest.run_digest(written)} (sha256 over every artifact's canonical digest)", highlight=False
    )
