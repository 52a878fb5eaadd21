"""Running a sweep's chunks on Dask distributed workers.

Each worker process compiles the chunk function once (it is cached per process) and
sends its chunks' results back to the client, which streams them to the one HDF5
file as they arrive.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from . import _chunks as _sweep


def _compute(task):
    return task.compute()


def run_chunks_dask(params, y0s, *, client, n_transient, n_record, components, settings, chunk_size,
                    n_devices: int = 1, skip: Sequence[int] = (), on_chunk: Callable | None = None,
                    observe: bool = False):
    """Like `gearjax._sweep.run_chunks`, with the chunks computed by a Dask `client`
    (a `distributed.Client`, or a scheduler address such as ``tcp://host:8786``).
    `n_devices` is the number of JAX devices each worker splits a chunk over."""
    from distributed import Client, as_completed

    own = isinstance(client, str)
    if own:
        client = Client(client)
    try:
        n_ic = y0s.shape[1]
        futures = {}
        for index, idx, task in _sweep.chunk_tasks(
            params, y0s, n_transient=n_transient, n_record=n_record, components=components, settings=settings,
            chunk_size=chunk_size, n_devices=n_devices, skip=skip, observe=observe,
        ):
            fut = client.submit(_compute, task, pure=False, key=f"gearjax-chunk-{index}-{id(task)}")
            futures[fut] = (index, idx)
        for fut in as_completed(futures):
            index, idx = futures[fut]
            result = _sweep.unpack_chunk(fut.result(), len(idx), n_ic, n_record)
            if on_chunk is not None:
                on_chunk(index, idx, *result)
    finally:
        if own:
            client.close()
