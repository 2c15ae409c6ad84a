"""The console log handler of the CLI: logging never blocks or fails the thread that logs.

`ConsoleHandler` formats a record on the caller's thread and queues the text; its own writer
thread writes it to the stream (default: `sys.stderr` at each write). A console that blocks (a
full pipe nobody reads, a stuck journal) therefore costs queued, then dropped and counted
lines, never a stalled control loop; one that is gone (EPIPE once the reader closed its end, EIO
from a hung-up terminal) is replaced by /dev/null at the file-descriptor level, so later writes
and the interpreter's final flush succeed and the exit code stays the daemon's own.
"""

from __future__ import annotations

import logging
import os
import queue
import sys
import threading
import time
from typing import TextIO

__all__ = ["ConsoleHandler"]


class ConsoleHandler(logging.Handler):
    """A logging handler writing from its own thread; see the module docstring.

    Counters: `dropped` (no room in the queue of `capacity` lines), `failures` (records that
    could not be formatted, writes that failed). `broken` once the stream failed and was silenced.
    """

    def __init__(self, stream: TextIO | None = None, capacity: int = 1000, flush_timeout_s: float = 1.0) -> None:
        super().__init__()
        self._stream = stream
        self._queue: queue.Queue[str | None] = queue.Queue(capacity)
        self._flush_timeout_s = flush_timeout_s
        self._thread: threading.Thread | None = None
        self.dropped = 0
        self.failures = 0
        self.broken = False

    def emit(self, record: logging.LogRecord) -> None:  # called under self.lock (Handler.handle)
        try:
            text = self.format(record)
        except Exception:
            self.failures += 1
            return
        if self._thread is None:  # started on first use: a handler basicConfig ignores starts nothing
            self._thread = threading.Thread(target=self._write_loop, name="wmr-console", daemon=True)
            self._thread.start()
        try:
            self._queue.put_nowait(text)
        except queue.Full:
            self.dropped += 1

    def handleError(self, record: logging.LogRecord) -> None:
        """Count it; the default would write a traceback to stderr, which may be what failed."""
        self.failures += 1

    def flush(self) -> None:
        """Wait (up to flush_timeout_s) until every queued line has been written."""
        if self._thread is None or not self._thread.is_alive():
            return
        deadline_s = time.monotonic() + self._flush_timeout_s
        with self._queue.all_tasks_done:
            while self._queue.unfinished_tasks:
                left_s = deadline_s - time.monotonic()
                if left_s <= 0.0:
                    return
                self._queue.all_tasks_done.wait(left_s)

    def close(self) -> None:
        """Write what is queued (see flush), then end the writer thread."""
        self.flush()
        thread, self._thread = self._thread, None
        if thread is not None:
            try:
                self._queue.put_nowait(None)
            except queue.Full:  # the console is stuck: the daemon thread is left to the interpreter
                pass
            else:
                thread.join(self._flush_timeout_s)
        super().close()

    def _write_loop(self) -> None:
        while True:
            text = self._queue.get()
            try:
                if text is None:
                    return
                self._write(text)
            finally:
                self._queue.task_done()

    def _write(self, text: str) -> None:
        stream = self._stream if self._stream is not None else sys.stderr
        if stream is None:
            return
        try:
            stream.write(text + self.terminator)
            stream.flush()
        except (OSError, ValueError):  # EPIPE, EIO; ValueError: the stream was closed
            self.failures += 1
            if not self.broken:
                self.broken = True
                _silence(stream)

    terminator = "\n"


def _silence(stream: TextIO) -> None:
    """Point the stream's file descriptor (and stdout's, when it is the same file) at /dev/null."""
    try:
        fd = stream.fileno()
        fds = {fd}
        stat = os.fstat(fd)
        for other in (1, 2):
            try:
                o = os.fstat(other)
            except OSError:
                continue
            if (o.st_dev, o.st_ino) == (stat.st_dev, stat.st_ino):
                fds.add(other)  # 2>&1: stdout is the same broken pipe
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            for target in fds:
                os.dup2(devnull, target)
        finally:
            os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no file descriptor (a StringIO): nothing to redirect
        pass
