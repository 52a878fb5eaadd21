"""One writer per file: the writer lock, and a reader's question "who writes this file?"."""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import socket
import sys
from pathlib import Path

from ..errors import WriterRunning


def lock_path(path: Path) -> Path:
    """The lock file of `path`: `<path>.lock`."""
    return path.with_name(path.name + ".lock")


def _read_lock_info(fd) -> dict | None:
    try:
        raw = os.pread(fd, 4096, 0)
        return json.loads(raw) if raw else None
    except (OSError, ValueError):
        return None


def describe_holder(info: dict | None) -> str:
    """The lock holder `info` (pid, host, start, command) in words, for messages."""
    if not info:
        return "a process that has not yet said who it is"
    text = f"pid {info.get('pid')} on {info.get('host')}"
    if info.get("started"):
        text += f", since {info['started']}"
    if info.get("command"):
        text += f": {info['command']}"
    return text


class WriterLock:
    """One writer per file: an exclusive `flock` on `<path>.lock`, which also holds the
    writer's pid, host, start time and command (for messages and `gearjax info`).

    The kernel drops the lock when its process ends, SIGKILL included, so the lock of
    a killed run is stale at once and the next writer takes it over (`stale` then
    describes the run that held it). A live holder makes `acquire` raise
    [`WriterRunning`][] at once, before the file is touched.
    """

    def __init__(self, path, command_line: str | None = None):
        self.path = Path(path)
        self.lock_path = lock_path(self.path)
        self.command_line = command_line if command_line is not None else " ".join(sys.argv)
        self.fd: int | None = None
        self.stale: dict | None = None

    def acquire(self) -> WriterLock:
        if self.path.is_dir():
            raise IsADirectoryError(f"{self.path} is a directory")
        while True:
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise OSError(e.errno, f"cannot write in {self.path.parent}: {e.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                info = _read_lock_info(fd)
                os.close(fd)
                raise WriterRunning(f"{self.path} is being written by another run ({describe_holder(info)}); "
                                    "wait for it to finish or stop it") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the holder removed the lock file as we opened it: try again
        self.stale = _read_lock_info(fd)
        info = dict(pid=os.getpid(), host=socket.gethostname(), command=self.command_line,
                    started=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"))
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(info).encode(), 0)
        except OSError:
            pass  # a full disk: the lock holds without its description
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            if os.fstat(self.fd).st_ino == os.stat(self.lock_path).st_ino:
                self.lock_path.unlink()
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def writer_of(path) -> dict | None:
    """The live process writing `path` (its pid, host, start time, command), or None.

    A reader's check: it reads the lock file and asks the kernel whether its pid
    lives (on this host; on another host it trusts the file)."""
    lock = lock_path(Path(path))
    try:
        info = json.loads(lock.read_text() or "null")
    except (OSError, ValueError):
        return None
    if not isinstance(info, dict) or "pid" not in info:
        return None
    if info.get("host") == socket.gethostname():
        try:
            os.kill(int(info["pid"]), 0)
        except ProcessLookupError:
            return None
        except PermissionError:
            pass
    return info

