"""The pilot's control lock: one client holds the controls, the others watch and may ask for them.

With no pilot the controls are free (any client may operate, as with a single browser). Once a
client takes them, only it may change the run; the others' commands are refused with a message that
says who holds the controls. The pilot releases them (to the last client that asked, if any, else
free); a pilot who disconnects releases them too. Commands from the server itself (client None:
tests, the CLI) are never refused. Every change of hands is logged by the session with the client
that made it."""

from __future__ import annotations

__all__ = ["PilotLock"]


class PilotLock:
    """Who holds the controls (`holder`, a viser client id, or None: free) and who asked for them."""

    def __init__(self) -> None:
        self.holder: int | None = None
        """The client holding the controls; None: free."""
        self.asking: list[int] = []
        """Clients that asked for the controls, oldest first."""

    def allowed(self, client: int | None) -> bool:
        """May `client` operate the run now?"""
        return client is None or self.holder is None or client == self.holder

    def who(self) -> str:
        """The holder in words."""
        return "nobody (free)" if self.holder is None else f"client {self.holder}"

    def take(self, client: int) -> str:
        """`client` takes the free controls. Returns what happened, in words. Raises ValueError if
        another client holds them."""
        if self.holder not in (None, client):
            raise ValueError(f"client {self.holder} holds the controls: press Ask for the controls, and the pilot "
                             "hands them over with Release")
        self.holder = client
        self.asking = [c for c in self.asking if c != client]
        return f"client {client} took the controls"

    def release(self, client: int | None, reason: str = "released") -> str:
        """The holder (or the server) gives the controls up: to the last client that asked, else
        free. Returns what happened, in words ('' if `client` did not hold them)."""
        if client is not None and client != self.holder:
            self.asking = [c for c in self.asking if c != client]     # a watcher that left asks no more
            return ""
        old = self.holder
        self.holder = self.asking.pop() if self.asking else None
        self.asking = [c for c in self.asking if c != self.holder]
        to = f"to client {self.holder}" if self.holder is not None else "(now free)"
        return f"client {old} {reason} the controls {to}"

    def ask(self, client: int) -> str:
        """`client` asks the pilot for the controls. Returns what happened, in words."""
        if self.holder is None or self.holder == client:
            return self.take(client)
        if client not in self.asking:
            self.asking.append(client)
        return f"client {client} asks client {self.holder} for the controls"
