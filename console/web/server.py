"""The viser server of the console: bound to exactly the address asked (loopback by default, a
busy port refused rather than silently moved), with viser's public share tunnel disabled (the
console has no authentication)."""

from __future__ import annotations

import errno
import ipaddress
import socket
import sys
from typing import Any

__all__ = ["NO_AUTH_WARNING", "ConsoleError", "is_loopback", "check_port_free", "make_server"]

NO_AUTH_WARNING = ("WARNING: the console has no authentication: anyone who can reach {url} can watch and fly "
                   "the simulation. Bind to 127.0.0.1 (the default) unless you trust the network.")


class ConsoleError(RuntimeError):
    """The console cannot start (busy port, bad host)."""


def is_loopback(host: str) -> bool:
    """True for 'localhost' and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_port_free(host: str, port: int) -> None:
    """Raise ConsoleError if (host, port) cannot be bound (busy, or not an address of this host)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        # the same option asyncio's server sets: a port in TIME_WAIT is free, a listening one is not
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise ConsoleError(f"port {port} on {host} is already in use (another `amc serve`?); "
                                   f"stop that program or pick another port with --port") from None
            raise ConsoleError(f"cannot bind {host}:{port}: {exc.strerror}") from None


def _neutralise_share(server: Any) -> None:
    """Make viser's share-URL requests (message ShareUrlRequest, sent by the share button or by
    any client that crafts one) do nothing: the public tunnel would expose an unauthenticated
    console to the internet."""
    from viser import _messages

    ws = server._websock_server
    for cls in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        if cls in ws._incoming_handlers:
            ws.unregister_handler(cls)

    def refuse(client_id: int, message: Any) -> None:
        print(f"amc: refused a share-URL request from client {client_id} (public tunnels are disabled)",
              file=sys.stderr)

    ws.register_handler(_messages.ShareUrlRequest, refuse)

    def no_share(*args: Any, **kwargs: Any) -> None:
        return None

    server.request_share_url = no_share   # the instance attribute shadows the method


def make_server(host: str = "127.0.0.1", port: int = 8080) -> Any:
    """A viser server bound to exactly (host, port) (port 0: a free one), share disabled.
    Raises ConsoleError for a busy port (viser would silently take the next one)."""
    import viser

    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConsoleError(f"--port = {port!r}: must be an integer in [0, 65535]")
    if port != 0:
        check_port_free(host, port)
    server = viser.ViserServer(host=host, port=port, label="Aerial manipulation console", verbose=False)
    if port != 0 and server.get_port() != port:   # lost a race for the port: viser moved on
        got = server.get_port()
        server.stop()
        raise ConsoleError(f"port {port} on {host} is already in use (viser would have moved to {got}); "
                           "pick another port with --port")
    _neutralise_share(server)
    server.gui.configure_theme(show_share_button=False, control_width="large", dark_mode=False)
    return server
