"""Write files atomically: to a temporary file in the same folder, then rename over the target.

:func:`atomic_path` writes one file; :func:`staged_paths` writes all outputs of one command or none (every
output to a temporary beside its target, all renamed at the end; on any failure the temporaries are removed);
:func:`check_writable` refuses, before any computing, an output path that could not be written;
:func:`interrupts_raise` turns SIGINT/SIGTERM into :class:`Interrupted`, so that a stopped command unwinds
through the same cleanup (temporaries removed, children stopped) as a failed one.
"""

from __future__ import annotations

import os
import signal
import tempfile
import threading
from contextlib import contextmanager
from typing import Any, Iterator, Sequence

from .errors import FormatError

__all__ = ["atomic_path", "write_text", "staged_paths", "check_writable", "check_folder_writable", "Interrupted",
           "interrupts_raise"]


class Interrupted(BaseException):
    """SIGINT or SIGTERM stopped a command (a BaseException, like KeyboardInterrupt, so that no ``except
    Exception`` swallows it). ``exit_status`` is 128 + the signal's number (130, 143); ``run`` is a convert's
    partial :class:`thbcad.convert.ConvertRun` (its summary written) when the interrupt stopped a convert."""

    def __init__(self, signum: int, run: Any = None) -> None:
        super().__init__(signum)
        self.signum, self.run = int(signum), run

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def _raise_interrupted(signum: int, frame: Any) -> None:
    raise Interrupted(signum)


@contextmanager
def interrupts_raise() -> Iterator[None]:
    """Inside the block SIGINT and SIGTERM raise :class:`Interrupted` (main thread only; elsewhere nothing
    changes); the previous handlers come back after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, _raise_interrupted) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _temp_beside(target: str) -> str:
    folder = os.path.dirname(os.path.abspath(target))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(target)[1], dir=folder)
    os.close(fd)
    return tmp


def _publish(tmp: str, target: str) -> None:
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes the file private; give it the usual permissions
    os.replace(tmp, target)


def _remove(path: str) -> None:
    try:
        os.remove(path)
    except FileNotFoundError:
        pass


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it is removed."""
    target = os.fspath(path)
    tmp = _temp_beside(target)
    try:
        yield tmp
        _publish(tmp, target)
    except BaseException:
        _remove(tmp)
        raise


@contextmanager
def staged_paths(targets: Sequence[str | os.PathLike]) -> Iterator[dict[str, str]]:
    """All outputs of one command or none: yield {target: temporary path beside it}; when the block succeeds,
    every temporary is renamed onto its target, otherwise (an error, an interrupt) all are removed. Should a
    rename fail half-way, the targets already renamed that did not exist before are removed too."""
    names = [os.fspath(t) for t in targets]
    temps: dict[str, str] = {}
    try:
        for name in names:
            temps[name] = _temp_beside(name)
        yield dict(temps)
        existed = {name: os.path.lexists(name) for name in names}
        done = []
        try:
            for name in names:
                _publish(temps[name], name)
                done.append(name)
        except BaseException:
            for name in done:
                if not existed[name]:
                    _remove(name)
            raise
    finally:
        for tmp in temps.values():
            _remove(tmp)


def check_folder_writable(folder: str | os.PathLike, what: str) -> None:
    """Raise :class:`FormatError` unless ``folder`` is an existing folder a file can be created in (tried: a
    read-only or immutable folder fails here, before any computing). ``what`` names the option in the message."""
    folder = os.fspath(folder)
    if not os.path.exists(folder):
        raise FormatError(f"{what}: the folder {folder} does not exist; create it first")
    if not os.path.isdir(folder):
        raise FormatError(f"{what}: {folder} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".tmp-probe-", dir=folder)
    except OSError as exc:
        raise FormatError(f"{what}: cannot write into {folder} ({exc.strerror or exc}); "
                          "choose a folder you can write to") from None
    os.close(fd)
    _remove(probe)


def check_writable(path: str | os.PathLike, what: str | None = None) -> None:
    """Raise :class:`FormatError` if a file could not be written at ``path``: it names an existing folder, its
    folder does not exist or cannot be written into."""
    path = os.fspath(path)
    what = what or path
    if os.path.isdir(path):
        raise FormatError(f"{what}: is an existing folder; give a file name")
    check_folder_writable(os.path.dirname(os.path.abspath(path)), what)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
