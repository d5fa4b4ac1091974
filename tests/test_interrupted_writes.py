"""An interrupted writer leaves the store clean: a write that is interrupted removes its
temporary, a sweep removes its own leftover temporaries as it stops (and nobody else's), and
the batches still running when Ctrl-C arrives are written with their results in the order a
finished batch's are (metrics, trajectories, specs, then the extras such as overview samples)."""

from __future__ import annotations

import os
from concurrent.futures import Future
from types import SimpleNamespace

import pytest

from purevfh.store import atomic
from purevfh.study import pool as poolmod


def test_an_interrupted_write_leaves_no_temporary_and_the_old_file(tmp_path):
    target = tmp_path / "part.bin"
    target.write_bytes(b"old")

    def write(tmp):
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic._write_atomically(target, write)
    assert atomic.temporaries(tmp_path) == []
    assert target.read_bytes() == b"old"


def test_remove_own_deletes_this_process_temporaries_only(tmp_path):
    (tmp_path / "metrics").mkdir()
    mine = atomic.temporary_for(tmp_path / "metrics" / "part-1.parquet")
    mine.write_bytes(b"x")
    # pid 1 is alive for the whole test: a temporary of another live writer
    other = tmp_path / "metrics" / ".part-2.parquet.1.deadbeef.tmp"
    other.write_bytes(b"y")
    assert atomic.writer_pid(other) == 1 != os.getpid()
    assert atomic.remove_own(tmp_path) == [mine]
    assert not mine.exists() and other.exists()


class _Executor:
    """Just enough of a LocalPool for run_pool: futures that are already done."""

    workers = 1
    kind = "local"

    def submit(self, fn, specs, *args, key=None):
        f = Future()
        r = specs[0].run_id
        f.set_result((f"metrics{r}", f"traj{r}", f"samples{r}"))
        return f

    def classify(self, e):  # pragma: no cover - no future fails here
        raise AssertionError(e)

    def restart(self):  # pragma: no cover
        raise AssertionError("restart")


def test_batches_running_at_ctrl_c_are_written_in_the_finished_order():
    calls = []

    def write(*args):
        calls.append(args)
        if len(calls) == 1:  # Ctrl-C lands while the first finished batch is written
            raise KeyboardInterrupt

    batches = {r: [SimpleNamespace(run_id=r)] for r in "ab"}
    with pytest.raises(KeyboardInterrupt):
        poolmod.run_pool(list(batches.values()), _Executor(), "none", "numpy", write)
    # both were submitted (2 per worker); the one still running at the interrupt is written by
    # the interrupt path with the arguments of outcome()'s call
    assert len(calls) == 2
    first, second = calls
    left = ({"a", "b"} - {first[2][0].run_id}).pop()
    assert second == (f"metrics{left}", f"traj{left}", batches[left], f"samples{left}")
