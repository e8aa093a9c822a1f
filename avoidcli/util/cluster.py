"""Running a stage's independent tasks on a Ray cluster: ``--ray ADDRESS`` (the extra ``avoidcli[ray]``).

A stage that can spread its work (record: episodes; eval and the suite: shares of the worlds) hands
``run_tasks`` a function and one argument tuple per task. What makes the result the same bytes as one
local run, whatever the cluster's size and whichever node runs what:

- every seed follows from a task's index (an episode's, a shard's), never from a worker or a node;
- a task's input files travel with it, by content (``Bundle``, through Ray's object store), and it
  writes only into a temporary folder of its own; its output comes back as a value, and the driver
  writes it, atomically (no shared filesystem anywhere);
- a task whose node or worker process dies is retried elsewhere (Ray's ``max_retries``); a task's own
  exception is not retried (it would fail again) and comes back as one line naming what it was on.

Nothing here imports Ray until a stage is asked to use it, and nothing of the stages imports Ray.
Addresses: ``local`` starts a Ray on this machine for the run; ``auto`` joins the cluster that
``ray start`` made here; ``HOST:PORT`` (the head's GCS port, 6379 by default) joins that one.
"""

from __future__ import annotations

import os
import socket
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from avoidcli.errors import AvoidError
from avoidcli.util.fileio import sha256_bytes, write_bytes
from avoidcli.util.reuse import json_digest

RAY_MISSING = (
    "--ray needs Ray, which is not installed here: pip install 'avoidcli[ray]' "
    "(in a checkout: .venv/bin/pip install -c constraints.txt -e '.[ray]')"
)
CONNECT_TIMEOUT_S = 5.0  # a head that does not answer a TCP connect in this long is not there


@dataclass(frozen=True)
class Cluster:
    """Where a stage's tasks run: a Ray address and what each task asks of a node."""

    address: str = "local"
    cpus_per_task: float = 1.0
    max_retries: int = 3  # system failures only (a node or worker lost), never the task's own error


def from_option(address: str | None, cpus_per_task: float = 1.0) -> Cluster | None:
    """The ``--ray`` option's cluster (None: the local backend, as without the option), joined now:
    a missing extra or an address nothing answers at is one line before any work starts."""
    if address is None:
        return None
    address = address.strip()
    if not address:
        raise AvoidError("--ray: empty address; pass --ray local, --ray auto or --ray HOST:PORT")
    if cpus_per_task <= 0:
        raise AvoidError(f"--ray-cpus: {cpus_per_task} CPUs per task; pass a number above 0 (1 is the default)")
    cluster = Cluster(address, cpus_per_task)
    connect(cluster)
    return cluster


def _check_reachable(address: str) -> None:
    """A one-line error now for an address nothing answers at (ray.init would retry for a minute)."""
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise AvoidError(
            f"--ray {address}: not an address; pass HOST:PORT (the head's port, 6379 by default), auto or local"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as e:
        raise AvoidError(
            f"--ray {address}: nothing answers there ({e.strerror or e}); check that 'ray start --head' runs on "
            f"{host} and that port {port} is open from here (ray status --address {address})"
        ) from None


def connect(cluster: Cluster):
    """Ray, initialised for ``cluster`` (once per process); a one-line error if it cannot be."""
    try:
        import ray  # the optional extra: only a run with --ray loads it
    except ImportError:
        raise AvoidError(RAY_MISSING) from None
    if ray.is_initialized():
        return ray
    kwargs = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if cluster.address not in ("local", "auto"):
        _check_reachable(cluster.address)
    try:
        if cluster.address == "local":
            ray.init(**kwargs)
        else:
            ray.init(address=cluster.address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        hint = "start one with 'ray start --head', or pass --ray local" if cluster.address == "auto" else "check it"
        raise AvoidError(f"--ray {cluster.address}: could not join the cluster ({first}); {hint}") from None
    return ray


# ---------------------------------------------------------------- inputs by content
@dataclass
class Bundle:
    """Input files shipped to the tasks by content: each task's node writes them once, under a folder
    named by the bundle's digest and mirroring their absolute paths (so a file another names by a
    relative path, an ensemble's members, is found beside it), and reads them from there."""

    files: dict[str, bytes] = field(default_factory=dict)

    @classmethod
    def of(cls, paths) -> Bundle:
        b = cls()
        for p in paths:
            if p is None:
                continue
            path = Path(p).resolve()
            if path.is_dir():
                for f in sorted(path.rglob("*")):
                    if f.is_file() and not f.name.startswith("."):
                        b.files[str(f)] = f.read_bytes()
            elif path.is_file():
                b.files[str(path)] = path.read_bytes()
        return b

    @property
    def digest(self) -> str:
        return json_digest(sorted((k, sha256_bytes(v)) for k, v in self.files.items()))

    def root(self) -> Path:
        return Path(tempfile.gettempdir()) / "avoid-ray-inputs" / self.digest[:16]

    def materialize(self) -> Callable[[str | None], str | None]:
        """Write the files on this node (once: a node's later tasks find them) and return the map
        from a path as the driver named it to where it lies here."""
        root = self.root()
        for name, data in self.files.items():
            dest = root / name.lstrip("/")
            if not dest.is_file() or dest.stat().st_size != len(data):
                write_bytes(dest, data)  # atomic: two tasks on one node never see a half-written file

        def here(path: str | None) -> str | None:
            if path is None or path == "":
                return path
            if not Path(path).is_absolute():  # resolved here it would mean this node's working folder
                raise ValueError(f"Bundle.materialize: {path} is relative; the driver names inputs by absolute paths")
            return str(root / str(path).lstrip("/"))

        return here


def absolute(path: str | None) -> str | None:
    """A path as the driver resolves it (what a task's inputs are named by)."""
    return str(Path(path).resolve()) if path else path


def read_folder(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by its relative path: what a task sends back."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def write_folder(files: dict[str, bytes], folder: Path) -> None:
    """A task's files written under ``folder``, each atomically."""
    for name, data in files.items():
        write_bytes(folder / name, data)


# ---------------------------------------------------------------- tasks
def _on_node(fn, *args):
    """A task as it runs on a node: its result and the node it ran on (the progress bar's counts)."""
    import ray  # on the node, where Ray runs this

    return fn(*args), ray.get_runtime_context().get_node_id()


def run_tasks(
    cluster: Cluster,
    fn: Callable,
    calls: list[tuple],
    what: str,
    on_result: Callable[[int, object], None],
    describe: Callable[[int], str],
    progress: bool = True,
    shared: dict | None = None,
) -> Counter:
    """``fn(*calls[i])`` for every i on the cluster; ``on_result(i, value)`` on the driver as each
    finishes (the caller writes its files). ``shared`` values (a Bundle, a config) are put in the
    object store once and passed by reference: an argument ``("shared", key)`` becomes that value.
    A task's exception ends the run with one line (``describe(i)`` says what it was on); the tasks
    not yet finished are cancelled. Returns how many tasks each node ran."""
    from tqdm import tqdm  # only long loops show progress

    ray = connect(cluster)
    refs_of = {k: ray.put(v) for k, v in (shared or {}).items()}
    remote = ray.remote(num_cpus=cluster.cpus_per_task, max_retries=cluster.max_retries, retry_exceptions=False)(
        _on_node
    )
    pending = {}
    for i, args in enumerate(calls):
        args = tuple(refs_of[a[1]] if isinstance(a, tuple) and len(a) == 2 and a[0] == "shared" else a for a in args)
        pending[remote.remote(fn, *args)] = i  # top-level arguments: Ray resolves references only there
    nodes: Counter = Counter()
    bar = tqdm(total=len(pending), desc=f"{what} (ray)", unit="task", disable=not progress)
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                try:
                    value, node = ray.get(ref)
                except ray.exceptions.RayTaskError as e:
                    cause = getattr(e, "cause", None)
                    msg = str(cause) if isinstance(cause, AvoidError) else f"{type(cause).__name__}: {cause}"
                    raise AvoidError(f"{what} on the cluster, {describe(i)}: {msg.splitlines()[0]}") from e
                except ray.exceptions.RayError as e:  # retries spent: the node or worker kept dying
                    first = str(e).strip().splitlines()[0]
                    raise AvoidError(
                        f"{what} on the cluster, {describe(i)}: lost after {cluster.max_retries} retries ({first}); "
                        "check the cluster (ray status) and run again: finished tasks are reused"
                    ) from e
                on_result(i, value)
                nodes[node[:8]] += 1
                bar.set_postfix_str(" ".join(f"{n}:{c}" for n, c in sorted(nodes.items())))
                bar.update()
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        bar.close()
    return nodes


def task_tmpdir(prefix: str) -> tempfile.TemporaryDirectory:
    """A task's own output folder on its node (removed when the task returns)."""
    return tempfile.TemporaryDirectory(prefix=f"avoid-{prefix}-{os.getpid()}-")
