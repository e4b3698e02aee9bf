"""The daemon's listening socket, bound before the data directory is touched: a daemon that
cannot listen must leave nothing behind."""

from __future__ import annotations

import socket
from pathlib import Path

from service.data_lock import DataDirBusy, holder_of
from service.errors import Conflict


class PortInUse(Conflict):
    def __init__(self, host: str, port: int, reason: str) -> None:
        super().__init__(f"port={port}: cannot listen on {host}:{port}: {reason}")
        self.field, self.value = "port", port


def bind_listener(host: str, port: int, data_dir: Path) -> socket.socket:
    """A bound TCP socket (uvicorn calls listen). When the port is taken by the daemon of
    this same data directory, DataDirBusy names it; else PortInUse."""
    try:
        family, kind, proto, _, addr = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)[0]
    except socket.gaierror as exc:
        raise PortInUse(host, port, f"unknown host ({exc.strerror})") from None
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        holder = holder_of(data_dir)
        if holder is not None:
            raise DataDirBusy(data_dir, holder) from None
        raise PortInUse(host, port, exc.strerror or str(exc)) from None
    return sock


def bound_port(sock: socket.socket) -> int:
    return int(sock.getsockname()[1])
