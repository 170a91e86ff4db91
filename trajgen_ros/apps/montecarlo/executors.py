"""
Where the runs execute: local worker processes, or a Dask distributed cluster.

Both send the :class:`~.runs.Campaign` to each worker once and then only run indices, and both
call the same :func:`~.runs.run_one`, so a run's numbers do not depend on the executor.

- :class:`LocalExecutor`: ``concurrent.futures.ProcessPoolExecutor`` (the platform's start
  method; the campaign starts every worker with its first runs, before it starts the progress
  bar's thread); the campaign goes to each worker process through the pool's initializer; the
  workers ignore SIGINT (the parent decides what a Ctrl-C stops).
- :class:`DaskExecutor`: ``distributed.Client`` on a scheduler address; the campaign is
  scattered to every worker (``broadcast=True``) and each run is one task.  ``distributed`` is
  an optional extra (``pip install 'trajgen_ros[cluster]'``), imported only here.
"""

import concurrent.futures as cf
import os
import signal
import time

from trajgen_ros.core.validation import InputError

from .runs import run_one

#: Seconds to wait for a Dask scheduler before giving up.
CONNECT_TIMEOUT_S = 5.0

_CAMPAIGN = None


def _init_worker(campaign):
    global _CAMPAIGN
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _CAMPAIGN = campaign


def _run_local(index):
    return run_one(_CAMPAIGN, index)


class LocalExecutor:
    """K worker processes on this machine."""

    def __init__(self, workers):
        self.workers = int(workers)
        self.pool = None

    def start(self, campaign):
        """Start the worker processes, each holding ``campaign``."""
        self.pool = cf.ProcessPoolExecutor(max_workers=self.workers, initializer=_init_worker,
                                           initargs=(campaign,))

    @property
    def slots(self):
        """How many runs may be in flight at once."""
        return 2 * self.workers

    def describe(self):
        return f"local, {self.workers} worker process{'es' if self.workers > 1 else ''}"

    def submit(self, index):
        return self.pool.submit(_run_local, index)

    def wait(self, futures, timeout):
        """The finished ones among ``futures`` (at most ``timeout`` seconds of waiting)."""
        done, _ = cf.wait(futures, timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return done

    @staticmethod
    def result(future):
        return future.result()

    @staticmethod
    def cancel(future):
        """Cancel a run not started yet; True if it will not run."""
        return future.cancel()

    def close(self, wait=True):
        if self.pool is not None:
            self.pool.shutdown(wait=wait, cancel_futures=True)


class DaskExecutor:
    """The runs as tasks of a Dask distributed cluster."""

    def __init__(self, address, *, field="--scheduler"):
        try:
            import distributed
        except ImportError:
            raise InputError(field, "needs the distributed package (pip install "
                             "'trajgen_ros[cluster]')", address) from None
        self._distributed = distributed
        try:
            self.client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S,
                                             set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError(field, f"cannot reach the Dask scheduler within "
                             f"{CONNECT_TIMEOUT_S:g} s ({reason})", address) from None
        self.address = address
        threads = sum(self.client.nthreads().values()) or 1
        self._slots = 2 * threads
        self._campaign = None

    def start(self, campaign):
        """Send ``campaign`` to every worker once."""
        self._campaign = self.client.scatter(campaign, broadcast=True, hash=False)

    @property
    def slots(self):
        return self._slots

    def describe(self):
        return f"Dask scheduler {self.address}, {self._slots // 2} worker thread(s)"

    def submit(self, index):
        return self.client.submit(run_one, self._campaign, index, pure=False)

    def wait(self, futures, timeout):
        """The finished ones among ``futures`` (polled: the client is not the default one)."""
        end = time.monotonic() + timeout
        while True:
            done = {f for f in futures if f.done()}
            if done or time.monotonic() >= end:
                return done
            time.sleep(0.005)

    @staticmethod
    def result(future):
        return future.result()

    @staticmethod
    def cancel(future):
        if future.done():
            return False
        future.cancel()
        return True

    def close(self, wait=True):
        try:
            if self._campaign is not None:
                self._campaign.release()
        finally:
            self.client.close()


def make_executor(*, workers=None, scheduler=None):
    """
    :class:`DaskExecutor` connected to ``scheduler`` if given, else :class:`LocalExecutor`.

    Raises
    ------
    InputError
        ``--scheduler``: distributed missing, or no scheduler answers within
        :data:`CONNECT_TIMEOUT_S`.
    """
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers or os.cpu_count() or 1)
