"""A pseudo-terminal the host opens as a serial port, optionally published at a fixed path."""
from __future__ import annotations

import os
import tty
from pathlib import Path


class PtyError(OSError):
    pass


class PtyLink:
    """The simulator holds the master side; the host opens `path` (the slave) with pyserial.

    The simulator also keeps the slave open, so a host closing and reopening the port does not
    make the master read fail (EIO) in between.
    """

    def __init__(self, link_path: str | None = None) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline before the host sets its own mode
        os.set_blocking(self.master, False)
        self.device = os.ttyname(self._slave)
        self.link_path = None
        if link_path:
            p = Path(link_path)
            if p.is_symlink():
                p.unlink()
            elif p.exists():
                self.close()
                raise PtyError(f"--pty-link {link_path} exists and is not a symlink: remove it or "
                               "choose another path")
            p.parent.mkdir(parents=True, exist_ok=True)
            os.symlink(self.device, p)
            self.link_path = str(p)

    @property
    def path(self) -> str:
        return self.link_path or self.device

    def fileno(self) -> int:
        return self.master

    def read(self) -> bytes:
        try:
            return os.read(self.master, 65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:  # EIO: no slave open right now
            return b""

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.master, view)
            except BlockingIOError:
                continue  # the host is not reading: spin briefly rather than drop bytes
            view = view[n:]

    def close(self) -> None:
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.master = self._slave = -1
        if self.link_path:
            try:
                if Path(self.link_path).is_symlink():
                    os.unlink(self.link_path)
            except OSError:
                pass
