"""Sweep jobs for the web layer: submitted, flown in the background on the shared engine,
polled, cancelled. Bounded: a few jobs at a time, each in time; jobs live in memory only."""

from __future__ import annotations

import itertools
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any

from quadcore import InputError
from quadcore.sweep import MAX_DRONE_SAMPLES, MAX_FLIGHTS, Engine, Progress, Sweep, SweepTable, run_sweep

from .resources import load_example, scenario_files

MAX_ACTIVE_JOBS = 2  # sweeps running at once; another is answered 429
MAX_KEPT_JOBS = 32  # finished jobs kept for GET (the oldest finished is dropped first)
MAX_JOB_SECONDS = 900.0  # s, a job's wall time; past it the job stops as "timed_out" with the rows done
NICE = 10  # the sweep's worker threads yield the CPU to the server's requests (Linux thread priority)
FINISHED = ("done", "cancelled", "timed_out", "failed")


class Busy(Exception):
    """MAX_ACTIVE_JOBS sweeps are running (answered 429)."""


@dataclass
class Job:
    id: str
    sweep: Sweep
    status: str = "running"  # running | done | cancelled | timed_out | failed
    done: int = 0
    started: float = field(default_factory=time.time)  # s since the epoch
    finished: float | None = None
    table: SweepTable | None = None
    error: str | None = None
    engine: str | None = None  # where it runs, in words (once the engine is up)
    cancel: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None

    @property
    def total(self) -> int:
        return self.sweep.n_designs

    def state(self, *, rows: bool = False) -> dict[str, Any]:
        """Progress; with ``rows``, once finished, also the table's columns and rows (JSON-ready)."""
        end = self.finished or time.time()
        out = {"id": self.id, "status": self.status, "done": self.done, "total": self.total,
               "elapsed": end - self.started, "paths": list(self.sweep.paths), "error": self.error,
               "engine": self.engine if self.table is None else self.table.engine,
               "finished": self.status in FINISHED}  # fmt: skip
        if rows and self.table is not None:
            out.update(columns=self.table.columns, rows=self.table.records())
        return out


class Jobs:
    """The server's sweep jobs on one :class:`~quadcore.sweep.Engine` (embedded, or the cluster
    named by ``serve --scheduler`` / FORMATION_DESIGNER_SCHEDULER)."""

    def __init__(self, engine: Engine | None = None, *, time_limit: float = MAX_JOB_SECONDS) -> None:
        self.engine = engine or Engine()
        self.time_limit = time_limit
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        self._count = itertools.count(1)

    def submit(self, sweep: Sweep) -> Job:
        with self._lock:
            active = [j for j in self._jobs.values() if j.status == "running"]
            if len(active) >= MAX_ACTIVE_JOBS:
                raise Busy(f"{len(active)} sweeps are running (at most {MAX_ACTIVE_JOBS}); wait for one or DELETE it")
            job = Job(f"{next(self._count)}-{uuid.uuid4().hex[:8]}", sweep)
            self._jobs[job.id] = job
            self._trim()
        job.thread = threading.Thread(target=self._run, args=(job,), name=f"sweep-{job.id}", daemon=True)
        job.thread.start()
        return job

    def _trim(self) -> None:
        finished = sorted((j for j in self._jobs.values() if j.status in FINISHED), key=lambda j: j.finished or 0.0)
        for j in finished[: max(0, len(self._jobs) - MAX_KEPT_JOBS)]:
            del self._jobs[j.id]

    def _run(self, job: Job) -> None:
        def progress(p: Progress) -> None:
            job.done = p.done

        try:
            job.engine = self.engine.describe()  # (starts the engine on the first sweep)
            table = run_sweep(job.sweep, engine=self.engine, progress=progress, cancel=job.cancel, time_limit=self.time_limit, nice=NICE)
            job.table, job.done, job.status = table, len(table.rows), table.status
        except Exception as exc:  # noqa: BLE001 - a failed job reports why; the server goes on
            job.status, job.error = "failed", f"{type(exc).__name__}: {exc}"
        finally:
            job.finished = time.time()

    def get(self, job_id: str) -> Job:
        job = self._jobs.get(job_id)
        if job is None:
            raise KeyError(job_id)
        return job

    def list(self) -> list[Job]:
        return list(self._jobs.values())

    def cancel(self, job_id: str, *, wait: float = 5.0) -> Job:
        """Stop a running job (its blocks not started are dropped) and forget it; the job
        returned holds the rows done."""
        job = self.get(job_id)
        if job.status == "running":
            job.cancel.set()
            if job.thread is not None:
                job.thread.join(wait)
        with self._lock:
            self._jobs.pop(job_id, None)
        return job

    def shutdown(self) -> None:
        """The server stops: running jobs are cancelled (their rows are lost with the server)."""
        for job in self.list():
            if job.status == "running":
                job.cancel.set()
        for job in self.list():
            if job.thread is not None:
                job.thread.join(5.0)
        self.engine.close()


_shared: Engine | None = None
_shared_lock = threading.Lock()


def shared_engine() -> Engine:
    """The process's embedded engine, for designer sessions started without one (tests, scripts)."""
    global _shared
    with _shared_lock:
        if _shared is None:
            _shared = Engine()
        return _shared


def limits() -> dict[str, Any]:
    """The bounds on a sweep job (served by /api/catalog and documented in the README)."""
    return {"max_flights": MAX_FLIGHTS, "max_drone_samples": MAX_DRONE_SAMPLES, "max_active_jobs": MAX_ACTIVE_JOBS,
            "max_job_seconds": MAX_JOB_SECONDS, "max_kept_jobs": MAX_KEPT_JOBS}  # fmt: skip


def parse(data: Any) -> Sweep:
    """A sweep from JSON, its ``base`` a scenario or a shipped scenario's name; InputError names the field."""
    if not isinstance(data, dict):
        raise InputError("sweep", f"must be a JSON object, got {type(data).__name__}")
    base = data.get("base")
    if isinstance(base, str):
        name = base.removesuffix(".json")
        if name not in scenario_files():
            raise InputError("base", f"no shipped scenario {base!r}; shipped: {sorted(scenario_files())} (or give the scenario itself)")
        data = {**data, "base": load_example(name)}
    return Sweep.from_dict(data)
