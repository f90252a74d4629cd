"""Run a function over many items on a Dask distributed cluster.

One piece of code for every command that can send its work to a cluster with
``--scheduler`` (reports, sweeps, the fit benchmark's coverage study): connect,
map with unique task keys, yield each result as it completes, and turn a lost
worker or an unreachable scheduler into one line instead of a traceback. It
imports ``distributed`` only when called.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from wormtrack.errors import InputError, describe_error

__all__ = ["dask_map"]

_CONNECT_TIMEOUT_S = 10.0


def _knock(address: str) -> None:
    """Raise OSError or ValueError unless a Dask scheduler answers at ``address``.

    A Client whose connection fails is left half started: when it is collected it
    spends twice its timeout closing, so a command that could not reach its
    scheduler would hang that long after its error. A bare connection first avoids it.
    """
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    from distributed.comm import connect

    async def knock() -> None:
        comm = await connect(address, timeout=_CONNECT_TIMEOUT_S)
        await comm.close()

    with ThreadPoolExecutor(1) as thread:  # a fresh event loop, even when the caller runs one (a notebook)
        thread.submit(asyncio.run, knock()).result()


def _connect(scheduler: Any):
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        _knock(str(scheduler))
        return Client(str(scheduler), timeout=_CONNECT_TIMEOUT_S, set_as_default=False), True
    except (OSError, TimeoutError, ValueError) as error:
        raise InputError(f"cannot connect to the Dask scheduler at {scheduler}: {describe_error(error)}") from None


def dask_map(function: Callable[[Any], Any], items: Sequence[Any], scheduler: Any, *,
             name: str = "wormtrack") -> Iterator[tuple[int, Any, str | None]]:
    """Run ``function`` on every item on a Dask distributed cluster, yielding as each completes.

    Parameters
    ----------
    function : callable
        A picklable (module-level) function of one item.
    items : sequence
        Its arguments, each picklable.
    scheduler : str or distributed.Client
        A Dask scheduler address (``tcp://host:8786``) or a client (not closed here).
    name : str
        Prefix of the tasks' keys.

    Yields
    ------
    (index, result, error)
        The item's position, what ``function`` returned (None on failure) and, if it
        raised or its worker died, the reason in one line (else None).

    Raises
    ------
    InputError
        The scheduler cannot be reached.
    """
    from distributed import as_completed

    client, owned = _connect(scheduler)
    futures = []
    try:
        # Unique keys: the same item in two runs must not share (or cancel) a task.
        keys = [f"{name}-{i}-{os.urandom(4).hex()}" for i in range(len(items))]
        futures = client.map(function, list(items), pure=False, key=keys)
        index_of = {f.key: i for i, f in enumerate(futures)}
        for future in as_completed(futures, loop=client.loop):
            try:
                yield index_of[future.key], future.result(), None
            except Exception as error:  # noqa: BLE001 - KilledWorker, a lost connection, ...
                yield index_of[future.key], None, f"on the Dask cluster: {describe_error(error)}"
            finally:
                future.release()
    finally:
        for future in futures:
            if not future.done():
                future.cancel()
        if owned:
            client.close()
