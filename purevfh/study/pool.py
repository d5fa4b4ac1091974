"""The loop that runs a sweep's batches on an executor (:mod:`purevfh.study.executors`) and
writes each result as it arrives: a dead worker's batches are retried alone, a batch that keeps
killing its worker is marked error after :data:`MAX_ATTEMPTS`.
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass

from purevfh.model.errors import SweepError
from purevfh.model.spec import RunSpec

from . import executors as ex
from .tasks import error_rows, execute_batch

#: Times a batch may kill its worker (while running alone) before its runs are marked error.
MAX_ATTEMPTS = 3


@dataclass
class Job:
    specs: list[RunSpec]
    attempts: int = 0  # times this batch was alone in a pool whose worker died
    suspect: bool = False  # was in flight when a worker died: runs alone until it resolves


def run_pool(batches, executor, trajectories, engine, write) -> int:
    """Run batches on ``executor`` (:mod:`purevfh.study.executors`), writing each result as it
    arrives (the progress bar follows the completed futures). A dead local worker breaks the
    pool: it is rebuilt and the batches that were in flight become suspects, each run alone; a
    suspect that kills its worker while alone counts an attempt and is marked error after
    MAX_ATTEMPTS. A Dask scheduler resubmits a lost worker's tasks itself; a task it gives up
    is marked error. A failure that ends the sweep (a worker with other software, the
    scheduler gone) raises a one-line SweepError. Returns the number of resubmissions."""
    pending = deque(Job(b) for b in batches)
    running: dict[Future, Job] = {}
    retried = 0
    interrupted = False
    workers = executor.workers

    def submit_more():
        while pending and not interrupted and len(running) < 2 * workers:
            if any(j.suspect for j in running.values()):
                return
            if pending[0].suspect and running:
                return
            job = pending[0]
            future = executor.submit(execute_batch, job.specs, trajectories, engine,
                                     key=ex.task_key("batch", job.specs, trajectories, engine))
            running[future] = pending.popleft()  # only once submitted: a broken pool loses none

            if job.suspect:
                return

    def outcome(f: Future, job: Job, broken: list[Job]) -> None:
        """Write a finished future's result, or say what its failure means."""
        try:
            result = f.result()
        except Exception as e:  # noqa: BLE001 - every failure is classified below
            failure = executor.classify(e)
            if failure.kind == ex.LOST:
                broken.append(job)
            elif failure.kind == ex.FATAL:
                raise SweepError(failure.message) from None
            else:  # GAVE_UP or FAILED: this batch's runs are errors, the sweep goes on
                write(error_rows(job.specs, failure.message, failure.attempts), None,
                      job.specs)
            return
        write(result[0], result[1], job.specs, *result[2:])

    try:
        while (pending and not interrupted) or running:
            broken: list[Job] = []
            pool_broken = False
            try:
                submit_more()
            except Exception as e:  # a worker died between batches: rebuild below
                if executor.classify(e).kind != ex.LOST:
                    raise
                pool_broken = True
            finished = []
            if running:
                try:
                    finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                except KeyboardInterrupt:
                    interrupted = True
                    continue
            for f in finished:
                outcome(f, running.pop(f), broken)
            if broken or pool_broken:
                # the pool is unusable: every future still running fails the same way
                for f, job in list(running.items()):
                    del running[f]
                    outcome(f, job, broken)
                executor.restart()
                if interrupted:
                    break
                if len(broken) == 1:  # it was alone in the pool: it killed its worker
                    broken[0].attempts += 1
                for job in reversed(broken):
                    if job.attempts >= MAX_ATTEMPTS:
                        write(error_rows(job.specs, f"worker process died (killed or out of "
                                          f"memory) on {job.attempts} attempts",
                                          job.attempts), None, job.specs)
                        continue
                    job.suspect = True
                    pending.appendleft(job)
                    retried += 1
    except KeyboardInterrupt:
        interrupted = True
        for f, job in list(running.items()):
            try:
                r = f.result()
                write(r[0], r[1], job.specs, *r[2:])  # as outcome() writes it
            except Exception:  # noqa: BLE001 - a batch lost in the interruption re-runs later
                pass
    finally:
        for f in running:
            f.cancel()  # a sweep that stops (error) leaves no queued task behind
    if interrupted:
        raise KeyboardInterrupt
    return retried
