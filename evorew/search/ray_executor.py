"""Ray executor: each Ray task runs :func:`~evorew.search.executors.run_chunk` on one chunk and
returns its results (checkpoint bytes, metrics, encoded episodes); the driver alone writes the
run store. A chunk whose worker or node is lost is run again with the same seeds
(:class:`RayExecutor`). Needs the ``evorew[ray]`` extra (``ray[default]>=2.40,<3``).

``address=""`` starts a private local Ray without the dashboard, bound to 127.0.0.1, even where
another Ray runs on the machine or ``ray start`` left its address behind (``ray.init(address=
"local")``; a plain ``ray.init()`` would join that one, or fail on a stale address). On Linux
Ray ignores ``_node_ip_address="127.0.0.1"`` and picks the outward interface unless
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (read when ray is imported; it makes Ray use the
loopback address as on macOS/Windows). We set it when ray is not imported yet, and the
equivalent private constant otherwise; every listening socket is then on 127.0.0.1 (checked
with ``ss -ltn``). Any other address (``auto``, ``HOST:6379``, ``ray://HOST:10001``) joins that
cluster, whose workers must have evorew installed.

A chunk's training updates reach the driver while it runs: its task hands every member's
metrics row to a small actor (:class:`_UpdateSink`, no CPU), which the driver drains each time it
polls and passes to the executor's ``observer`` (the progress display and the live viewer), as
the local executor does in process. Evaluation episodes come with the chunk's result.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from typing import Any

from evorew.search.executors import (
    CandidateJob,
    CandidateResult,
    ChunkObserver,
    ChunkSettings,
    run_chunk,
)

_LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
#: Seconds between checks that a local Ray this executor started still lives, while it waits
#: (and between the times it passes the chunks' training updates on).
POLL_S = 5.0
#: Seconds a task gathers training updates before it sends them to the driver's sink.
SEND_EVERY_S = 2.0


def _ray(loopback: bool = False) -> Any:
    if loopback and "ray" not in sys.modules:
        os.environ.setdefault(_LOOPBACK_ENV, "0")
    try:
        import ray
    except ImportError as e:
        raise RuntimeError(
            "the ray executor needs Ray: pip install 'evorew[ray]' (ray[default]>=2.40,<3)"
        ) from e
    if loopback:
        from ray._private import ray_constants

        ray_constants.ENABLE_RAY_CLUSTER = False  # private: keeps a local node on 127.0.0.1
    return ray


#: What to do when a cluster refuses the driver's token (Ray >= 2.5x turns token
#: authentication on by default).
TOKEN_HELP = (
    "the Ray cluster at {address} refused this driver's authentication token. Ray's token "
    "authentication is on by default: every node and the driver need the head's token. On the "
    "head run `ray get-auth-token` and copy the token to ~/.ray/auth_token on this machine (or "
    "set RAY_AUTH_TOKEN, or point RAY_AUTH_TOKEN_PATH at a file holding it); see "
    "paper_repro/README.md. Ray said: {error}"
)


def _join(ray: Any, address: str) -> None:
    """Join the cluster at ``address``; an authentication failure is a clear RuntimeError."""
    try:
        ray.init(address=address, log_to_driver=False)
    except Exception as e:  # noqa: BLE001 - ray.exceptions.AuthenticationError and kin
        if "auth" in type(e).__name__.lower() or "token" in str(e).lower():
            raise RuntimeError(TOKEN_HELP.format(address=address, error=e)) from e
        raise


class RayExecutor:
    """Runs chunks as Ray tasks, several at once.

    A chunk lost to an infrastructure fault (:func:`infrastructure_fault`: its worker killed or
    out of memory, its node lost) is submitted again with the same jobs, so the same seeds, up
    to ``retries`` times; each retry is reported on stderr, and a chunk lost more often comes
    back as failed candidates marked ``lost`` (their training states are kept for ``resume
    --retry-failed``). The driver retries rather than Ray (``max_retries=0``) so that each
    retry is reported and counted. A candidate that fails for its own reasons comes back from
    :func:`~evorew.search.executors.run_chunk` as a failed result and is not retried.

    A local Ray this executor started can itself be lost under it (`ray stop` from another
    shell, the OOM killer taking its raylet or GCS): :func:`local_ray_lost` checks after every
    error and every :data:`POLL_S` seconds of waiting. Then it starts a new one and submits
    every chunk in flight again, each counting an attempt; a chunk past its retries comes back
    as lost. The check must be prompt: Ray ends a driver whose GCS stays unreachable for a
    minute.

    Args:
      address: cluster to join; "" starts a local Ray on 127.0.0.1.
      num_cpus: CPUs of a locally started Ray.
      cpus_per_task, gpus_per_task: resources Ray reserves per chunk task.
      max_in_flight: chunks submitted at once; 0 = cluster CPUs // cpus_per_task (at least 1).
      backend: optional backend object shipped to workers instead of ``settings.backend``.
      retries: times a lost chunk is submitted again (``SearchConfig.fault_retries``).
    """

    def __init__(
        self,
        address: str = "",
        num_cpus: int = 2,
        cpus_per_task: float = 1.0,
        gpus_per_task: float = 0.0,
        max_in_flight: int = 0,
        backend: Any = None,
        retries: int = 2,
    ) -> None:
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        ray = _ray(loopback=not address)
        self._owns = not ray.is_initialized()
        self._local = self._owns and not address  # a local Ray this executor started
        self._num_cpus = num_cpus
        if self._owns:
            if address:
                _join(ray, address)
            else:
                self._start_local(ray)
        cpus = float(ray.cluster_resources().get("CPU", 1.0))
        self.max_in_flight = max_in_flight or max(1, int(cpus // max(cpus_per_task, 1e-9)))
        self.retries = retries
        self._task = ray.remote(num_cpus=cpus_per_task, num_gpus=gpus_per_task, max_retries=0)(
            _remote_chunk
        )
        self._backend = backend
        self.observer: ChunkObserver | None = None  # sees the chunks' training updates
        self._sink = _new_sink(ray)
        self._chunks: dict[_Chunk, Any] = {}  # handle -> the ref of its current attempt
        self._given_up: dict[_Chunk, BaseException] = {}  # lost past its retries with the Ray

    def _start_local(self, ray: Any) -> None:
        ray.init(
            address="local",
            num_cpus=self._num_cpus,
            include_dashboard=False,
            log_to_driver=False,
            _node_ip_address="127.0.0.1",
        )

    def submit(self, jobs: list[CandidateJob], settings: ChunkSettings) -> Any:
        handle = _Chunk(jobs, settings)
        self._send(handle)
        return handle

    def _send(self, handle: _Chunk) -> None:
        """Submit (again) the chunk of ``handle``; its task sends its training updates to the
        sink only when someone watches them (an undrained sink would only grow)."""
        sink = self._sink if self.observer is not None else None
        self._chunks[handle] = self._task.remote(handle.jobs, handle.settings, self._backend, sink)

    def wait(self, handles: list[Any]) -> tuple[Any, list[CandidateResult]]:
        """Block until one submitted chunk finishes; (its handle, its results). A chunk lost
        more than ``retries`` times comes back as failed candidates."""
        ray = _ray()
        while True:
            for handle in handles:
                if handle in self._given_up:
                    del self._chunks[handle]
                    return handle, _lost(handle, self._given_up.pop(handle))
            by_ref = {self._chunks[h]: h for h in handles}
            ready, _ = ray.wait(list(by_ref), num_returns=1, timeout=POLL_S)
            self._pass_updates(ray)
            if not ready:
                if self._local and local_ray_lost(ray):
                    self._restart(LocalRayLostError("its raylet or GCS process has exited"))
                continue
            handle = by_ref[ready[0]]
            try:
                results = ray.get(ready[0])
            except Exception as e:  # noqa: BLE001 - a lost task fails its candidates, not the run
                if self._local and local_ray_lost(ray, e):
                    self._restart(e)
                    continue
                if infrastructure_fault(ray, e) and handle.attempts <= self.retries:
                    self._retry(handle, e)
                    continue
                results = _lost(handle, e) if infrastructure_fault(ray, e) else _failed(handle, e)
            del self._chunks[handle]
            return handle, results

    def _pass_updates(self, ray: Any) -> None:
        """Hand the training updates the tasks have sent since the last call to the
        observer; none when the sink is gone with a lost Ray (the restart makes a new one)."""
        if self.observer is None:
            return
        try:
            rows = ray.get(self._sink.drain.remote(), timeout=POLL_S)
        except Exception:  # noqa: BLE001 - a lost sink loses updates, never the run
            return
        for candidate, row in rows:
            self.observer.update(candidate, row)

    def _retry(self, handle: _Chunk, error: BaseException) -> None:
        ids = ", ".join(j.candidate for j in handle.jobs)
        print(
            f"evorew: chunk [{ids}] lost to {type(error).__name__}; running it again with the "
            f"same seeds (retry {handle.attempts} of {self.retries})",
            file=sys.stderr,
        )
        handle.attempts += 1
        self._send(handle)

    def _restart(self, error: BaseException) -> None:
        """The local Ray this executor started is gone: start a new one and submit every chunk
        in flight again, each counting an attempt; one past its retries is given up (the
        next :meth:`wait` returns it as lost)."""
        ray = _ray(loopback=True)
        again = [h for h in self._chunks if h not in self._given_up]
        for handle in again:
            if handle.attempts > self.retries:
                self._given_up[handle] = error
        again = [h for h in again if h not in self._given_up]
        print(
            f"evorew: the local Ray this run started was lost ({type(error).__name__}); "
            f"starting a new one and running the {len(again)} chunk(s) in flight again with "
            f"the same seeds ({len(self._chunks) - len(again)} past their retries)",
            file=sys.stderr,
        )
        with contextlib.suppress(Exception):  # a dead Ray may not shut down cleanly
            ray.shutdown()
        self._start_local(ray)
        self._sink = _new_sink(ray)
        for handle in again:
            handle.attempts += 1
            self._send(handle)

    def close(self) -> None:
        ray = _ray()
        if ray.is_initialized():
            for handle, ref in list(self._chunks.items()):
                if handle not in self._given_up:
                    with contextlib.suppress(Exception):  # e.g. a Ray lost meanwhile
                        ray.cancel(ref, force=True)
        self._chunks.clear()
        self._given_up.clear()
        if self._owns and ray.is_initialized():
            ray.shutdown()


class _Chunk:
    """A submitted chunk (the handle the loop holds): its jobs and settings, and how many
    times it has been submitted."""

    def __init__(self, jobs: list[CandidateJob], settings: ChunkSettings) -> None:
        self.jobs, self.settings, self.attempts = jobs, settings, 1


#: Ray's exceptions for work lost with its worker or node, not raised by the work itself.
_FAULTS = (
    "WorkerCrashedError",
    "NodeDiedError",
    "LocalRayletDiedError",
    "ObjectLostError",
    "OutOfMemoryError",
)


def infrastructure_fault(ray: Any, error: BaseException) -> bool:
    """Whether ``error`` (raised by ``ray.get``) says the task was lost with its worker or
    node (killed, out of memory, preempted) rather than raised by the chunk's own code (a
    ``RayTaskError``, which retrying would only repeat)."""
    ex = ray.exceptions
    lost = tuple(getattr(ex, name) for name in _FAULTS if hasattr(ex, name))
    return isinstance(error, lost) and not isinstance(error, ex.RayTaskError)


class LocalRayLostError(RuntimeError):
    """The local Ray an executor started has lost its raylet or GCS process."""


def local_ray_lost(ray: Any, error: BaseException | None = None) -> bool:
    """Whether this process's local Ray itself is gone (``error`` says its raylet died, or its
    raylet or GCS process has exited), so that a retry must start a new one: submitted to the
    dead one, it would fail at once."""
    if error is not None and isinstance(error, getattr(ray.exceptions, "LocalRayletDiedError", ())):
        return True
    node = getattr(getattr(ray, "_private", None), "worker", None)
    node = getattr(node, "_global_node", None)  # private: the node ray.init started
    try:
        return any(kind in ("raylet", "gcs_server") for kind, _ in node.dead_processes())
    except Exception:  # noqa: BLE001 - no node, or another Ray version: assume it lives
        return False


def _lost(handle: _Chunk, error: BaseException) -> list[CandidateResult]:
    """The chunk's candidates, failed because it was lost with its worker or its Ray."""
    tries = f" (submitted {handle.attempts} times)" if handle.attempts > 1 else ""
    reason = f"ray task failed{tries}: {type(error).__name__}: {str(error)[:300]}"
    return [CandidateResult(j.candidate, "failed", reason, lost=True) for j in handle.jobs]


def _failed(handle: _Chunk, error: BaseException) -> list[CandidateResult]:
    """The chunk's candidates, failed because its task raised (not a loss: not retried)."""
    reason = f"ray task failed: {type(error).__name__}: {str(error)[:300]}"
    return [CandidateResult(j.candidate, "failed", reason) for j in handle.jobs]


class _UpdateSink:
    """A Ray actor that holds the training updates the tasks send until the driver drains
    them."""

    def __init__(self) -> None:
        self._rows: list[tuple[str, dict]] = []

    def put(self, rows: list[tuple[str, dict]]) -> None:
        self._rows.extend(rows)

    def drain(self) -> list[tuple[str, dict]]:
        rows, self._rows = self._rows, []
        return rows


def _new_sink(ray: Any) -> Any:
    return ray.remote(num_cpus=0)(_UpdateSink).remote()


class _Sender:
    """A task's observer: gathers its training updates and sends them to the sink every
    :data:`SEND_EVERY_S` seconds (one message, not one per row), and the rest at the end."""

    def __init__(self, sink: Any) -> None:
        self.sink, self._rows, self._sent = sink, [], time.monotonic()

    def update(self, candidate: str, row: dict) -> None:
        self._rows.append((candidate, {k: _plain(v) for k, v in row.items()}))
        if time.monotonic() - self._sent >= SEND_EVERY_S:
            self.flush()

    def evaluated(self, candidate: str, records: list) -> None:
        """Evaluation episodes come back with the chunk's result."""

    def flush(self, wait: bool = False) -> None:
        """Send the gathered rows; ``wait``: until the sink holds them (the task's last send,
        so that the driver, which drains the sink once it sees the task done, finds them: the
        sink orders one caller's messages, not this task's against the driver's)."""
        if self._rows:
            with contextlib.suppress(Exception):  # a lost driver or sink: train on regardless
                ref = self.sink.put.remote(self._rows)
                if wait:
                    _ray().get(ref, timeout=60)
        self._rows, self._sent = [], time.monotonic()


def _plain(v: Any) -> Any:
    """A numpy scalar as a Python number (a smaller message); anything else unchanged."""
    return v.item() if hasattr(v, "item") and getattr(v, "ndim", 1) == 0 else v


def _remote_chunk(
    jobs: list[CandidateJob], settings: ChunkSettings, backend: Any = None, sink: Any = None
) -> list[CandidateResult]:
    sender = _Sender(sink) if sink is not None else None
    try:
        return run_chunk(jobs, settings, backend, sender)
    finally:
        if sender is not None:
            sender.flush(wait=True)
