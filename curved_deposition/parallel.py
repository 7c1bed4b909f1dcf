# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Independent jobs (a plan's layers, their rings, their fills) shared with helper processes.

``ordered_map`` calls a module-level function on every job and returns the results in job
order, the same as in one process: this process takes jobs itself and hands the others to the
helper processes that are ready, so a helper still starting (about 1.3 s of imports) never
holds a plan up.  Helpers are fresh interpreters (``subprocess``: fork + exec, safe from the
threaded ROS node; unlike multiprocessing's spawn and forkserver they never re-run the caller's
``__main__``), kept for later plans of the process and stopped at its exit; each reads jobs
from its stdin, so it exits when the caller does, even one that was killed.  A job's exception
is raised here as it was raised there (type and message; the helper's traceback is a note);
when the caller stops early (an exception from ``progress``: a cancel), busy helpers are
killed so that none works on for nothing.  A ``Pool`` holds the helpers for several job lists
whose later jobs run where the earlier ones did, and find there what those kept (``keep``).
"""

import atexit
from collections import deque
import importlib
import json
import logging
import os
import pickle
import queue
import select
import signal
import struct
import subprocess
import sys
import threading
import traceback
from typing import Any, Callable, Dict, Hashable, List, Optional, Sequence, Tuple
import uuid

HEARTBEAT_S = 0.1     # progress is reported at least this often while only helpers work
AUTO_MAX_WORKERS = 8  # ``workers: 0`` takes the usable cores, at most this many
_HEADER = struct.Struct('<Q')
_SERVE = ('import json, sys; sys.path[:] = json.loads(sys.argv[1]); '
          'from curved_deposition.parallel import serve; serve(sys.argv[2:])')
LOG = logging.getLogger(__name__)


def worker_count(setting: int) -> int:
    """Return the processes to take jobs for a ``workers`` setting: 0 = one per core, capped."""
    if setting > 0:
        return setting
    return max(1, min(len(os.sched_getaffinity(0)), AUTO_MAX_WORKERS))


class _Helper:
    """One helper process: jobs go into its stdin, replies come out of its stdout."""

    def __init__(self, preload: Sequence[str]) -> None:
        """Start the interpreter, importing ``preload`` modules before it says it is ready."""
        self.process = subprocess.Popen(
            [sys.executable, '-P', '-c', _SERVE, json.dumps(sys.path), *preload],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
        self.owner = os.getpid()
        self.ready = False

    def fileno(self) -> int:
        """Return the descriptor replies arrive on (for ``select``)."""
        return self.process.stdout.fileno()

    def send(self, message: Any) -> None:
        """Write one pickled message."""
        _write(self.process.stdin, message)

    def receive(self) -> Any:
        """Read one reply; EOFError when the helper has exited."""
        return _read(self.process.stdout)

    def stop(self) -> None:
        """Kill the helper and reap it."""
        self.process.kill()
        self.process.wait()


_LOCK = threading.Lock()
_HELPERS: List[_Helper] = []
_KEPT: Dict[Tuple[str, Hashable], Any] = {}   # what jobs of a pool kept in this process


def _top_up(helpers: int, preload: Sequence[str]) -> List[_Helper]:
    """Drop helpers that exited, start more up to ``helpers``; return the first ``helpers``."""
    _HELPERS[:] = [h for h in _HELPERS if h.owner == os.getpid() and h.process.poll() is None]
    try:
        _HELPERS.extend(_Helper(preload) for _ in range(helpers - len(_HELPERS)))
    except OSError as exc:     # no interpreter to start (embedded Python): work here alone
        LOG.warning('cannot start a planning helper (%s); planning in one process', exc)
    return _HELPERS[:helpers]


def ordered_map(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int,
                progress: Callable[[float], None], preload: Sequence[str] = ()) -> List[Any]:
    """Return [fn(job) for job in jobs] computed by ``workers`` processes (this one included).

    ``progress`` is called with the share of jobs done after each job, and every HEARTBEAT_S
    while only helpers work; an exception from it (or a job) stops the work and is raised.
    One process when ``workers`` is 1, when there is one job, or when another thread of this
    process is using the helpers.
    """
    with Pool(workers, preload) as pool:
        return pool.run(fn, jobs, progress)


def keep(pool: str, key: Hashable, value: Any) -> None:
    """Keep a job's ``value`` in this process for later jobs of ``pool`` (``Pool.run_where``)."""
    _KEPT[pool, key] = value


def kept(pool: str, key: Hashable) -> Any:
    """Return what a job of ``pool`` kept here under ``key``; None if none did (here)."""
    return _KEPT.get((pool, key))


def _forget(pool: str) -> None:
    """Drop what the jobs of ``pool`` kept in this process."""
    for key in [key for key in _KEPT if key[0] == pool]:
        del _KEPT[key]


class Pool:
    """This process and helpers for the job lists of one plan, later jobs where earlier ones ran.

    ``run`` shares jobs as ``ordered_map`` says and notes which process ran each; a job may
    ``keep`` what a later one needs under the pool's ``token``, so that it never travels (the
    dome's pieces and rings pickle to 209 MB), and ``run_where`` runs job i where job i of that
    ``run`` ran.  A job whose helper has died runs here and finds nothing kept, so jobs must
    then redo the work.  The helpers are the pool's until it is left; then what its jobs kept
    is dropped everywhere.
    """

    def __init__(self, workers: int, preload: Sequence[str] = ()) -> None:
        """Ask for ``workers`` processes (this one included); they are taken on entry."""
        self.token = uuid.uuid4().hex
        self.workers, self.preload = workers, preload
        self.helpers: List[_Helper] = []
        self.places: List[Optional[_Helper]] = []
        self.locked = False

    def __enter__(self) -> 'Pool':
        """Take the helpers, unless another thread of this process holds them (work here)."""
        if self.workers > 1 and _LOCK.acquire(blocking=False):
            self.locked = True
            self.helpers = _top_up(self.workers - 1, self.preload)
        return self

    def __exit__(self, *_: Any) -> None:
        """Drop what the jobs kept, here and in the helpers, and give the helpers back."""
        _forget(self.token)
        for helper in [h for h in self.helpers if h.ready and h in self.places]:
            try:
                helper.send((_forget, self.token))
                helper.receive()
            except (EOFError, OSError):       # killed by a cancel, or died
                pass
        if self.locked:
            _LOCK.release()

    @property
    def width(self) -> int:
        """Count the processes the pool has: this one and its helpers (ready or not)."""
        return 1 + len(self.helpers)

    @property
    def shared(self) -> bool:
        """Tell whether helpers ran jobs of the last ``run``."""
        return any(place is not None for place in self.places)

    def run(self, fn: Callable[[Any], Any], jobs: Sequence[Any],
            progress: Callable[[float], None]) -> List[Any]:
        """Return [fn(job) for job in jobs] (see ``ordered_map``), noting where each ran."""
        self.places = [None] * len(jobs)
        if not self.helpers or len(jobs) < 2:
            return _here(fn, jobs, progress)
        return _shared(fn, jobs, self.helpers, progress, self.places)

    def run_where(self, fn: Callable[[Any], Any], jobs: Sequence[Tuple[int, Any]],
                  progress: Callable[[float], None]) -> List[Any]:
        """Return [fn(job) for i, job in jobs], each run where job i of the last ``run`` ran."""
        places = [self.places[i] for i, _ in jobs]
        if all(place is None for place in places):
            return _here(fn, [job for _, job in jobs], progress)
        return _shared(fn, [job for _, job in jobs], self.helpers, progress, places, sticky=True)


def _here(fn: Callable[[Any], Any], jobs: Sequence[Any],
          progress: Callable[[float], None]) -> List[Any]:
    """Return [fn(job) for job in jobs], all in this process."""
    results = []
    for job in jobs:
        results.append(fn(job))
        progress(len(results) / len(jobs))
    return results


def _shared(fn: Callable[[Any], Any], jobs: Sequence[Any], helpers: List[_Helper],
            progress: Callable[[float], None], places: Optional[List[Optional[_Helper]]] = None,
            sticky: bool = False) -> List[Any]:
    """Run the jobs here and on the helpers as they get ready; kill them if this stops early.

    This process takes the even jobs first, from the first, helpers the odd ones, from the
    last (``_queues``).  Each ready helper is fed by a thread of its own, so it gets its next job
    (and its reply is read) while this thread works on one.  ``places`` gets the helper that
    ran each job (None: this process); with ``sticky`` it says where each must run, and a
    helper's jobs come here only if it dies.
    """
    results: List[Any] = [None] * len(jobs)
    queues = _queues(len(jobs), helpers, places if sticky else None)
    replies, done = queue.Queue(), 0
    fed: Dict[_Helper, threading.Thread] = {}
    try:
        while done < len(jobs):
            for helper in _got_ready(helpers):
                if helper not in fed:
                    fed[helper] = threading.Thread(
                        target=_feed, daemon=True,
                        args=(helper, fn, jobs, queues.get(helper, queues[None]),
                              helper not in queues, replies))
                    fed[helper].start()
            job = _next(queues[None])
            if job is not None:
                results[job] = fn(jobs[job])
                done += 1
            for reply in _replies(replies, HEARTBEAT_S if job is None else 0.0):
                done += _take(reply, results, queues, helpers, places)
            progress(done / len(jobs))
    except BaseException:
        for todo in queues.values():
            todo.clear()
        for helper in helpers:
            helper.stop()
        raise
    finally:
        for thread in fed.values():
            thread.join()
    return results


def _queues(count: int, helpers: List[_Helper],
            places: Optional[List[Optional[_Helper]]]) -> Dict[Optional[_Helper], deque]:
    """Return the jobs to do by process: all in one queue (key None), or each where placed.

    The one queue holds the even jobs, then the odd ones backwards: this process takes from
    its front and helpers from its back, so each gets every other job while both have some,
    a mix of a part's flat and curved layers (the flat ones come first), and the later jobs
    placed where these ran are as evenly shared (the dome's fills were 1.05 s here against
    0.67 s in the helper when this process took the first half).  A job placed on a helper
    that has died since is this process's.
    """
    if places is None:
        return {None: deque([*range(0, count, 2), *range(count - 1 - count % 2, 0, -2)])}
    queues: Dict[Optional[_Helper], deque] = {None: deque()}
    queues.update((helper, deque()) for helper in helpers)
    for job, place in enumerate(places):
        queues[place if place in queues else None].append(job)
    return queues


def _next(todo: deque, last: bool = False) -> Optional[int]:
    """Return the first job left to do (the ``last`` for helpers), or None when none is left."""
    try:
        return todo.pop() if last else todo.popleft()
    except IndexError:
        return None


def _got_ready(helpers: List[_Helper]) -> List[_Helper]:
    """Return the helpers ready for jobs (their imports done), reading who has just got so."""
    starting = [h for h in helpers if not h.ready]
    for helper in select.select(starting, [], [], 0.0)[0] if starting else []:
        try:
            helper.receive()
            helper.ready = True
        except EOFError:
            helpers.remove(helper)
    return [h for h in helpers if h.ready]


def _feed(helper: _Helper, fn: Callable[[Any], Any], jobs: Sequence[Any], todo: deque,
          last: bool, replies: queue.Queue) -> None:
    """Give a helper jobs from ``todo`` (its ``last``) until none is left, replying to replies.

    A reply is (job, helper, kind, value, records); kind is 'done', 'error' (value the
    exception, also one pickling the job or the reply) or 'exited' (the helper died or was
    killed).
    """
    while True:
        job = _next(todo, last)
        if job is None:
            return
        try:
            helper.send((fn, jobs[job]))
            replies.put((job, helper) + helper.receive())
        except (EOFError, OSError):
            replies.put((job, helper, 'exited', None, []))
            return
        except Exception as exc:  # raised again in the caller's thread
            replies.put((job, helper, 'error', exc, []))
            return


def _replies(replies: queue.Queue, wait: float) -> List[tuple]:
    """Return the replies in the queue, waiting up to ``wait`` s for the first."""
    found = []
    try:
        found.append(replies.get(timeout=wait) if wait > 0 else replies.get_nowait())
        while True:
            found.append(replies.get_nowait())
    except queue.Empty:
        return found


def _take(reply: tuple, results: List[Any], queues: Dict[Optional[_Helper], deque],
          helpers: List[_Helper], places: Optional[List[Optional[_Helper]]]) -> int:
    """Take a helper's reply: 1 when it finished a job, else 0 (its jobs are now this process's).

    Its log records are logged here; an error is raised here; ``places`` notes where a job ran.
    """
    job, helper, kind, value, records = reply
    for record in records:
        logger = logging.getLogger(record.name)
        if logger.isEnabledFor(record.levelno):
            logger.handle(record)
    if kind == 'error':
        raise value
    if kind == 'exited':
        LOG.warning('a planning helper exited (status %s); its work is done here instead',
                    helper.process.wait())
        helpers.remove(helper)
        queues[None].appendleft(job)
        queues[None].extend(queues.pop(helper, ()))
        return 0
    results[job] = value
    if places is not None:
        places[job] = helper
    return 1


def _write(stream, message: Any) -> None:
    """Write a message: its pickle's length, then the pickle."""
    data = pickle.dumps(message, pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)))
    stream.write(data)


def _read(stream) -> Any:
    """Read a message written by ``_write`` from an unbuffered stream; EOFError at its end."""
    size = _HEADER.unpack(_read_exactly(stream, _HEADER.size))[0]
    return pickle.loads(_read_exactly(stream, size))


def _read_exactly(stream, size: int) -> bytearray:
    """Read ``size`` bytes from an unbuffered stream; EOFError if it ends first."""
    data = bytearray(size)
    view, got = memoryview(data), 0
    while got < size:
        count = stream.readinto(view[got:])
        if not count:
            raise EOFError
        got += count
    return data


class _Records(logging.Handler):
    """Keeps a helper's log records to send back with its reply, formatted, so they pickle."""

    def __init__(self) -> None:
        """Start with no records."""
        super().__init__(logging.INFO)
        self.records: List[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        """Keep the record with its message and exception text filled in."""
        record.msg, record.args = record.getMessage(), None
        if record.exc_info:
            record.exc_text = logging.Formatter().formatException(record.exc_info)
            record.exc_info = None
        self.records.append(record)

    def take(self) -> List[logging.LogRecord]:
        """Return the records kept since the last call."""
        records, self.records = self.records, []
        return records


def serve(preload: Sequence[str]) -> None:
    """Run jobs from stdin until it closes: the helper side of ``ordered_map``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C is the caller's to handle
    replies = os.fdopen(os.dup(1), 'wb', buffering=0)
    os.dup2(2, 1)                                   # a stray print goes to stderr
    records = _Records()
    logging.getLogger().addHandler(records)
    logging.getLogger().setLevel(logging.INFO)
    for name in preload:
        importlib.import_module(name)
    _write(replies, ('ready', None, []))
    jobs = sys.stdin.buffer.raw
    while True:
        try:
            fn, job = _read(jobs)
        except EOFError:
            return
        try:
            reply = ('done', fn(job))
        except Exception as exc:  # raised again in the caller
            exc.add_note(''.join(traceback.format_exception(exc)))
            reply = ('error', exc)
        _write(replies, reply + (records.take(),))


def _stop_all() -> None:
    """Stop this process's helpers (at exit): close their stdin, kill one that lingers."""
    for helper in _HELPERS:
        if helper.owner != os.getpid():
            continue
        helper.process.stdin.close()
        try:
            helper.process.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            helper.stop()


atexit.register(_stop_all)
