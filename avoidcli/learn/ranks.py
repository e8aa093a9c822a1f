"""Data-parallel training's ranks: how many processes train, which one this is, its device, and the
sums over ranks of what each measured (torchrun's environment; one process without it)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from avoidcli.learn.hardware import resolve_device


@dataclass
class Ranks:
    world_size: int
    rank: int
    device: torch.device

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_writer(self) -> bool:  # rank 0 writes the files
        return self.rank == 0


def start_ranks(tc) -> Ranks:
    """This process's rank and device; under torchrun, the process group.

    Data-parallel under torchrun (torch.distributed, DDP): every rank draws the same global
    batch and trains on its slice rank::N. Each rank's loss is normalised by the global
    batch's weight sum (rank_loss) and its dropout masks are the global batch's rows
    (GlobalBatchDropout), so the averaged gradient is the one-process gradient for every
    loss option and any batch size >= N, and N ranks take the steps one process takes up to
    float summation order (tests/test_ddp.py states the tolerance)."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    ranks = Ranks(world_size, int(os.environ.get("RANK", "0")), resolve_device(tc.device))
    if ranks.distributed:
        import torch.distributed as dist  # only data-parallel runs need it

        if ranks.device.type == "cuda":
            ranks.device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")) % torch.cuda.device_count())
        if not dist.is_initialized():
            dist.init_process_group("nccl" if ranks.device.type == "cuda" else "gloo")
        if not tc.threads:  # ranks on one machine share its cores
            torch.set_num_threads(max(1, (os.cpu_count() or 1) // int(os.environ.get("LOCAL_WORLD_SIZE", world_size))))
    if tc.threads:
        torch.set_num_threads(tc.threads)
    return ranks


def sum_over_ranks(*values: float) -> list[float]:
    import torch.distributed as dist  # torch takes a second to import; modules that only sometimes need it keep it here

    t = torch.tensor(values, dtype=torch.float64)
    if dist.get_backend() == "nccl":
        t = t.cuda()
    dist.all_reduce(t)
    return t.cpu().tolist()


def end_ranks() -> None:
    """Every rank waits for the others, then leaves the process group."""
    import torch.distributed as dist  # only data-parallel runs need it

    dist.barrier()
    dist.destroy_process_group()
