"""Parallel map over items as a Prefect flow: the only place Prefect is used.

``map_items(fn, items)`` runs a picklable top-level ``fn(item)`` for every item and
returns the results in item order: on a Dask cluster (``dask_address``, via
``prefect_dask.DaskTaskRunner``), on a local process pool (``workers > 1``, via
``ProcessPoolTaskRunner``) or, for one worker, in-process without Prefect (same
retry and ordering semantics).  Prefect is imported lazily; its home is
``.prefect`` in the working directory the stage runs in (the project root under
``dvc repro``; git- and DVC-ignored), not the installed package's folder, unless
``PREFECT_HOME`` is set; telemetry is off and its loggers are silent unless the
user's environment says otherwise.  Prefect 3 needs an API server:
without ``PREFECT_API_URL`` one ephemeral server (127.0.0.1) is started once per
process and its URL is handed to the workers; a Dask cluster on other hosts
needs a reachable server (``prefect server start`` + ``PREFECT_API_URL``).
"""

from __future__ import annotations

import os
import sys
import threading
import warnings
from pathlib import Path
from typing import Any, Callable, Iterable

ENV_DEFAULTS = {
    "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
    "DO_NOT_TRACK": "1",
    "PREFECT_LOGGING_LEVEL": "CRITICAL",
    "PREFECT_SERVER_LOGGING_LEVEL": "CRITICAL",
    "PREFECT_LOGGING_TO_API_ENABLED": "false",
    "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "120",
}

_LOCK = threading.Lock()


class MapItemError(RuntimeError):
    """An item still failed after all retries."""


def configure_prefect_env() -> None:
    """Set Prefect environment defaults (never overriding the user's values): PREFECT_HOME is
    ./.prefect of the current working directory, where the stage runs."""
    os.environ.setdefault("PREFECT_HOME", str(Path.cwd() / ".prefect"))
    for key, value in ENV_DEFAULTS.items():
        os.environ.setdefault(key, value)


configure_prefect_env()  # cheap; must happen before anything imports prefect


def _item_error(desc: str, index: int, item: Any, attempts: int, exc: BaseException) -> MapItemError:
    shown = repr(item)
    shown = shown if len(shown) <= 80 else shown[:77] + "..."
    reason = " ".join(f"{type(exc).__name__}: {exc}".split())
    return MapItemError(f"{desc}: item {index} ({shown}) failed after {attempts} attempt(s): {reason}")


def _progress(total: int, desc: str):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, file=sys.stderr, dynamic_ncols=True)


def _apply(fn: Callable[[Any], Any], item: Any) -> Any:
    return fn(item)


def _is_crash(exc: BaseException) -> bool:
    """Worker/infrastructure failure (not an exception raised by ``fn``)."""
    from concurrent.futures import CancelledError
    from concurrent.futures.process import BrokenProcessPool

    names = {"KilledWorker", "CommClosedError", "CrashedRun", "CancelledRun", "TerminationSignal"}
    return isinstance(exc, (BrokenProcessPool, CancelledError)) or type(exc).__name__ in names


def _api_url() -> str:
    """The user's PREFECT_API_URL, else the URL of this process's ephemeral server."""
    from prefect.settings import PREFECT_API_URL

    url = PREFECT_API_URL.value()
    if url:
        return url
    with warnings.catch_warnings():  # third-party deprecation noise on import
        warnings.simplefilter("ignore", DeprecationWarning)
        from prefect.server.api.server import SubprocessASGIServer
    with _LOCK:
        server = SubprocessASGIServer()
        server.start()  # no-op when already running; stopped at exit
    return server.api_url


def _make_runner(workers: int, dask_address: str | None, n_items: int):
    import prefect.task_runners as task_runners

    n = max(1, min(workers, n_items))
    if not dask_address and hasattr(task_runners, "ProcessPoolTaskRunner"):
        return task_runners.ProcessPoolTaskRunner(max_workers=n)
    from prefect_dask import DaskTaskRunner

    if dask_address:
        return DaskTaskRunner(address=dask_address)
    return DaskTaskRunner(
        cluster_class="distributed.LocalCluster",
        cluster_kwargs={"n_workers": n, "threads_per_worker": 1, "processes": True},
    )


_JOBS: dict[str, dict] = {}  # flow-run state, kept out of the (pickled) flow object


def _flow_body(job_id: str) -> None:
    """Body of the Prefect flow: submit one task per pending item, collect as they finish."""
    from prefect.futures import as_completed

    job = _JOBS[job_id]
    futures = {}
    for i in job["indices"]:
        fut = job["task"].submit(job["fn"], job["items"][i])
        futures[fut.task_run_id] = (i, fut)
    for fut in as_completed([f for _, f in futures.values()]):
        i = futures[fut.task_run_id][0]
        try:
            job["outcomes"][i] = (True, fut.result())
        except BaseException as exc:  # noqa: BLE001 - reported by map_items
            job["outcomes"][i] = (False, exc)
        ok, value = job["outcomes"][i]
        if ok or not _is_crash(value):
            job["on_done"]()


def _run_flow(fn, items: list, indices: list[int], retries: int, workers: int,
              dask_address: str | None, desc: str, on_done: Callable[[], None]) -> dict:
    """One Prefect flow run over ``items[i] for i in indices``; returns {i: (ok, value_or_exc)}."""
    import uuid

    from prefect import flow, task
    from prefect.cache_policies import NO_CACHE
    from prefect.settings import PREFECT_API_URL, temporary_settings

    apply_task = task(_apply, name=desc, retries=retries, retry_delay_seconds=0,
                      cache_policy=NO_CACHE, persist_result=False, log_prints=False)
    job_id = uuid.uuid4().hex
    _JOBS[job_id] = dict(fn=fn, items=items, indices=indices, task=apply_task,
                         outcomes={}, on_done=on_done)
    map_flow = flow(_flow_body, name=f"map-{desc}",
                    task_runner=_make_runner(workers, dask_address, len(indices)),
                    persist_result=False, log_prints=False, validate_parameters=False)
    try:
        with temporary_settings(updates={PREFECT_API_URL: _api_url()}):
            map_flow(job_id)
        return _JOBS[job_id]["outcomes"]
    finally:
        _JOBS.pop(job_id, None)


def _run_inprocess(fn, items: list, retries: int, desc: str) -> list:
    results = []
    with _progress(len(items), desc) as bar:
        for i, item in enumerate(items):
            for attempt in range(retries + 1):
                try:
                    results.append(fn(item))
                    break
                except Exception as exc:  # noqa: BLE001 - retried, then reported
                    if attempt == retries:
                        raise _item_error(desc, i, item, retries + 1, exc) from exc
            bar.update(1)
    return results


def map_items(fn: Callable[[Any], Any], items: Iterable[Any], *, workers: int = 1,
              dask_address: str | None = None, retries: int = 2, desc: str = "items") -> list:
    """Run ``fn(item)`` for every item (as a Prefect flow) and return the results in item order.

    ``fn`` must be a picklable top-level function, importable by worker processes.
    A raising task is retried ``retries`` times; a crashed worker (broken process
    pool, killed Dask worker) gets up to ``retries`` fresh flow runs for its
    unfinished items.  When an item still fails, ``MapItemError`` names it.
    """
    items = list(items)
    retries = max(0, int(retries))
    if not items:
        return []
    if workers <= 1 and not dask_address:
        return _run_inprocess(fn, items, retries, desc)
    configure_prefect_env()
    results: dict[int, Any] = {}
    pending = list(range(len(items)))
    with _progress(len(items), desc) as bar:
        for round_ in range(retries + 1):
            outcomes = _run_flow(fn, items, pending, retries, workers, dask_address, desc,
                                 lambda: bar.update(1))
            crashed = []
            for i in pending:
                ok, value = outcomes.get(i, (False, RuntimeError("task did not report a result")))
                if ok:
                    results[i] = value
                elif _is_crash(value) and round_ < retries:
                    crashed.append(i)
                else:
                    attempts = round_ + 1 if _is_crash(value) else retries + 1
                    raise _item_error(desc, i, items[i], attempts, value) from value
            if not crashed:
                break
            pending = crashed
    return [results[i] for i in range(len(items))]
