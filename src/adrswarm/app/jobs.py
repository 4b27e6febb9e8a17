r"""Heavy work off the page's event loop: one worker thread that runs the latest job only.

Slider moves arrive faster than macro runs finish. :class:`LatestJob` keeps at most one job
waiting: a new submission replaces the waiting one (it is dropped, never run), and after taking
a job the worker waits ``debounce`` seconds for a newer one before it starts. When a job ends,
its callback gets ``(value, error)``, unless a newer job was submitted meanwhile (the result is
stale and dropped). Callbacks run on the worker thread; the page hands them to its event loop.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

__all__ = ["LatestJob"]

log = logging.getLogger(__name__)


class LatestJob:
    """A worker thread named ``name`` running the most recently submitted job."""

    def __init__(self, name: str, debounce: float = 0.0):
        self.name = name
        self.debounce = float(debounce)
        self._cond = threading.Condition()
        self._pending: tuple[int, Callable, Callable] | None = None
        self._ticket = 0
        self._running = False
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name=f"adrswarm-app-{name}", daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], object], done: Callable[[object, BaseException | None], None]) -> int:
        """Queue ``job()``; ``done(value, error)`` is called when it ends, if it is still the latest."""
        with self._cond:
            if self._closed:
                raise RuntimeError(f"the {self.name} worker is closed")
            self._ticket += 1
            self._pending = (self._ticket, job, done)
            self._cond.notify_all()
            return self._ticket

    @property
    def busy(self) -> bool:
        """Whether a job runs or waits."""
        with self._cond:
            return self._running or self._pending is not None

    def cancel(self) -> None:
        """Drop the waiting job and make a running one stale (its callback is not called)."""
        with self._cond:
            self._ticket += 1
            self._pending = None

    def close(self, timeout: float | None = None) -> None:
        """Stop the worker after the job it runs (the waiting one is dropped)."""
        with self._cond:
            self._closed = True
            self._pending = None
            self._cond.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _take(self):
        with self._cond:
            while self._pending is None and not self._closed:
                self._cond.wait()
            if self._closed:
                return None
            while self.debounce > 0:
                ticket = self._pending[0]
                self._cond.wait(self.debounce)
                if self._closed:
                    return None
                if self._pending is None or self._pending[0] == ticket:
                    break  # nothing newer arrived while waiting
            job, self._pending = self._pending, None
            if job is not None:
                self._running = True
            return job

    def _loop(self) -> None:
        while True:
            job = self._take()
            if job is None:
                with self._cond:
                    if self._closed:
                        return
                continue
            ticket, func, done = job
            value, error = None, None
            try:
                value = func()
            except Exception as exc:  # noqa: BLE001 - handed to the callback, the worker lives on
                error = exc
            with self._cond:
                self._running = False
                latest = ticket == self._ticket
            if latest:
                try:
                    done(value, error)
                except Exception:  # noqa: BLE001 - a failing callback must not end the worker
                    log.exception("callback of the %s job failed", self.name)
