"""Where the view listens: [HOST:]PORT parsed, loopback unless asked, bound before anything
starts so that a port in use is a clear error. Standard library only (the CLI imports it)."""
from __future__ import annotations

import errno
import socket

from gaitcast.errors import ConfigError

DEFAULT_PORT = 8765
LOOPBACK = "127.0.0.1"


def parse_address(spec, public: bool = False, flag: str = "--view") -> tuple[str, int]:
    """'PORT' or 'HOST:PORT' -> (host, port). Anything but loopback needs `public`."""
    text = str(spec if spec is not None else DEFAULT_PORT).strip()
    host, sep, port_s = text.rpartition(":")
    if not sep:
        host = LOOPBACK
    host = host.strip("[]") or LOOPBACK
    try:
        port = int(port_s)
    except ValueError:
        raise ConfigError(f"{flag} {text!r}: give a port (e.g. {flag} {DEFAULT_PORT}) or HOST:PORT; "
                          "port 0 picks a free one") from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"{flag} {text!r}: the port must be 0-65535")
    if not _is_loopback(host) and not public:
        raise ConfigError(f"{flag} {text!r}: {host} is reachable from the network; the view binds "
                          f"{LOOPBACK} unless you also pass --view-public (anyone who can reach the "
                          "address can watch the session), or reach it through `ssh -L`")
    return host, port


def _is_loopback(host: str) -> bool:
    return host in ("localhost", "::1") or host.startswith("127.")


def bind(host: str, port: int, flag: str = "--view") -> socket.socket:
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(fam, socket.SOCK_STREAM)
    try:
        sock.bind((host, port))
        sock.listen(16)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise ConfigError(f"{flag}: port {port} on {host} is already in use (another view or "
                              f"server); pick another port, e.g. {flag} {port + 1}, or 0 for a free one") from None
        if exc.errno == errno.EACCES:
            raise ConfigError(f"{flag}: no permission to bind port {port} on {host}; use a port "
                              "above 1023") from None
        raise ConfigError(f"{flag}: cannot bind {host}:{port} ({exc.strerror}); check the address") from None
    return sock


def public_warning(host: str) -> str | None:
    if _is_loopback(host):
        return None
    return (f"warning: the view listens on {host}, reachable from the network: anyone who can "
            "reach this machine can watch the session (no authentication)")


def url_of(sock: socket.socket) -> str:
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/"
