"""What training writes as it goes, beside the checkpoint: the metric lines (metrics.jsonl, read back
by ``read_metrics``), TensorBoard scalars, and the curves picture (curves.png)."""

from __future__ import annotations

from pathlib import Path

from avoidcli.errors import AvoidError
from avoidcli.util.fileio import atomic_path, loads_json


def plot_curves(metrics: list[dict], path: Path, title: str = "") -> None:
    import matplotlib  # matplotlib is slow to import, and only plotting needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib is slow to import, and only plotting needs it

    steps = [m["step"] for m in metrics]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    a.plot(steps, [m["train/loss"] for m in metrics], color="tab:blue", label="train")
    a.plot(steps, [m["test/loss"] for m in metrics], color="tab:red", label="test")
    a.set_xlabel("step")
    a.set_ylabel("cross-entropy loss")
    a.set_title("imitation loss")
    a.legend()
    b.plot(steps, [m["train/acc"] for m in metrics], color="tab:blue", label="train")
    b.plot(steps, [m["test/acc"] for m in metrics], color="tab:red", label="test")
    b.axhline(0.96, color="tab:blue", ls=":", lw=1, label="paper train 96%")
    b.axhline(0.81, color="tab:red", ls=":", lw=1, label="paper test 81%")
    b.set_xlabel("step")
    b.set_ylabel("clip accuracy")
    b.set_ylim(0, 1)
    b.set_title("accuracy")
    b.legend(fontsize=7, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


class TensorBoard:
    """train.tensorboard: every metrics line also as TensorBoard scalars at its step, in ``<out>/tensorboard/``.
    The event files carry wall-clock times, so they are not part of the run's reproducible bytes (the
    manifest leaves them out); metrics.jsonl stays the record."""

    def __init__(self, folder: Path):
        try:
            from torch.utils.tensorboard import SummaryWriter  # the optional extra avoidcli[tensorboard]
        except ImportError as e:
            raise AvoidError(
                f"train.tensorboard: needs the tensorboard package ({e}); pip install "
                "'avoidcli[tensorboard]' or set train.tensorboard=false"
            ) from None
        self.writer = SummaryWriter(log_dir=str(folder))

    def log(self, line: dict) -> None:
        for key, tag in TENSORBOARD_TAGS.items():
            if line.get(key) is not None:
                self.writer.add_scalar(tag, float(line[key]), int(line["step"]))
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


def read_metrics(path: Path, up_to_step: int) -> list[dict]:
    """metrics.jsonl's lines up to a checkpoint's step. The file is appended line by line, so a
    run killed mid-write may leave its last line torn: that one line is dropped (its step is
    redone), a torn line anywhere else is an error."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    metrics = []
    for i, ln in enumerate(lines):
        try:
            metrics.append(loads_json(ln, path))
        except ValueError:
            if i == len(lines) - 1:
                break
            raise AvoidError(
                f"{path}: line {i + 1} is not JSON; delete the file and train again without --resume"
            ) from None
    return [m for m in metrics if isinstance(m, dict) and m.get("step", 0) <= up_to_step]


# metrics.jsonl's keys as TensorBoard tags, namespaced as the field's tools (SB3, LeRobot) namespace theirs
TENSORBOARD_TAGS = {
    "train/loss": "loss/train",
    "test/loss": "loss/test",
    "train/depth_loss": "loss/depth_train",
    "train/acc": "acc/train",
    "test/acc": "acc/test",
    "clips_per_s": "perf/clips_per_s",
    "time_s": "perf/time_s",
    "epoch": "progress/epoch",
}
