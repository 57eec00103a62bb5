"""Row blocks as futures on a Dask cluster (``vsprite features DIR --dask ADDRESS``).

Dask is an optional extra (``pip install videosprites[dask]``). ADDRESS is a
scheduler (``tcp://HOST:PORT``) or ``local:N`` for a LocalCluster of N
single-threaded worker processes on 127.0.0.1. Workers read the project's
``sprites.h5`` themselves, so on a real cluster the folder must be reachable
at the same path on every worker. A task lost with its worker is rerun by the
scheduler; a block that fails for good stops the run with a message, and the
blocks already written stay for the next run to resume from.
"""
from __future__ import annotations

import contextlib
from typing import Callable, Iterable, Iterator

from ..errors import InputError, ParameterError

#: Seconds to wait for the scheduler before giving up.
CONNECT_TIMEOUT = 5
#: Extra tries of a task that raised (a lost worker is retried by the scheduler).
RETRIES = 2


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError("--dask needs dask.distributed, which is not installed: "
                         "pip install videosprites[dask]") from None
    return distributed


@contextlib.contextmanager
def connect(address: str) -> Iterator:
    """A ``distributed.Client`` for ``address`` (``tcp://HOST:PORT`` or ``local:N``),
    closed on exit; InputError within :data:`CONNECT_TIMEOUT` s when unreachable."""
    distributed = _distributed()
    if address.startswith("local:"):
        workers = address[len("local:"):]
        if not workers.isdigit() or int(workers) < 1:
            raise ParameterError(f"--dask local:N needs a whole number of workers N ≥ 1, got {address!r}")
        with distributed.LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                      host="127.0.0.1", dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            yield client
        return
    _probe(address)
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError, MemoryError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address} ({type(exc).__name__}); "
                         "start one (`dask scheduler`) or check the address, or use --dask local:2") from None
    with client:
        yield client


#: Seconds a scheduler has to send its handshake once connected (it does at once).
HANDSHAKE_TIMEOUT = 1.5
#: Most bytes a Dask handshake message has (its first 8 bytes give its length).
MAX_HANDSHAKE_BYTES = 1 << 20


def _probe(address: str) -> None:
    """Refuse, within :data:`CONNECT_TIMEOUT` s, an address where something that
    is not a Dask scheduler listens: a scheduler sends its handshake as soon as
    it accepts, starting with its length as a little-endian uint64, while e.g. an
    HTTP server waits for a request (distributed would then wait for minutes,
    or read text as a frame length and try to allocate exabytes)."""
    import socket
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(address if "://" in address else f"tcp://{address}")
        scheme, host, port = parts.scheme, parts.hostname, parts.port
    except ValueError:
        scheme = host = port = None
    if scheme != "tcp" or not host or not port:
        raise ParameterError(f"--dask needs tcp://HOST:PORT or local:N, got {address!r}")
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT) as s:
            s.settimeout(HANDSHAKE_TIMEOUT)
            head = s.recv(8, socket.MSG_WAITALL)
    except OSError as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address} ({type(exc).__name__}); "
                         "start one (`dask scheduler`) or check the address, or use --dask local:2") from None
    if len(head) < 8 or not 0 < int.from_bytes(head, "little") <= MAX_HANDSHAKE_BYTES:
        raise InputError(f"{address} does not answer like a Dask scheduler; check the address "
                         "(`dask scheduler` prints it), or use --dask local:2")


def worker_threads(client) -> int:
    """Threads of the smallest worker (numba and BLAS are limited to it per task)."""
    info = client.scheduler_info()["workers"]
    return max(1, min((w.get("nthreads", 1) for w in info.values()), default=1))


def on_every_worker(client, fn: Callable, *args, **kwargs) -> list:
    """Submit ``fn(*args, **kwargs)`` once to each worker (a single-threaded worker
    runs it before the blocks submitted after it) and return the futures, which
    the caller keeps until its blocks are done; this returns at once."""
    return [client.submit(fn, *args, workers=[w], allow_other_workers=False, pure=False, **kwargs)
            for w in client.scheduler_info()["workers"]]


def run_blocks(client, fn: Callable, jobs: Iterable[tuple[int, tuple]], **kwargs) -> Iterator[tuple[int, object]]:
    """Submit ``fn(*args, **kwargs)`` for each ``(key, args)`` and yield
    ``(key, result)`` as they finish (any order). A task that keeps failing
    raises InputError; the caller keeps what it received before."""
    distributed = _distributed()
    futures = {client.submit(fn, *args, pure=False, retries=RETRIES, **kwargs): key for key, args in jobs}
    try:
        for fut in distributed.as_completed(futures):
            try:
                yield futures[fut], fut.result()
            except distributed.KilledWorker:
                raise InputError("Dask workers kept dying while computing a block; the finished "
                                 "blocks are kept: rerun the same command to resume") from None
    finally:
        for fut in futures:
            fut.cancel()
