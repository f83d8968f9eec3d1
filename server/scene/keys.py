"""Per-connection session keys: what a participant's page holds instead of the invite token.

The invite token is long-lived (it opens the participant's session until the experimenter
issues a new one). Once a client is identified, the scene gives its page a random key valid for
:data:`KEY_TTL`; a reload of that browser tab reconnects with the key, so the token need not stay
in the address bar or anywhere the participant can copy it. Keys live in the scene server's
memory only: a restart of ``navstudy serve`` ends them, and the invite link works again.
"""

from __future__ import annotations

import secrets
import threading
import time

import viser

KEY_TTL = 12 * 3600.0  # (decision) s; one sitting with breaks, never days


class SessionKeys:
    """Session key -> participant id, each expiring :data:`KEY_TTL` after it was issued."""

    def __init__(self, ttl: float = KEY_TTL) -> None:
        self.ttl = ttl
        self._keys: dict[str, tuple[int, float]] = {}
        self._lock = threading.Lock()

    def issue(self, participant_id: int) -> str:
        key = secrets.token_urlsafe(24)
        now = time.monotonic()
        with self._lock:
            self._keys = {k: v for k, v in self._keys.items() if v[1] > now}
            self._keys[key] = (participant_id, now + self.ttl)
        return key

    def participant(self, key: str) -> int | None:
        """The participant of a live key, or None (unknown or expired)."""
        with self._lock:
            entry = self._keys.get(key)
        if entry is None or entry[1] <= time.monotonic():
            return None
        return entry[0]

    def forget(self, participant_id: int) -> None:
        """Drop every key of a participant (withdrawn)."""
        with self._lock:
            self._keys = {k: v for k, v in self._keys.items() if v[0] != participant_id}


def hand_key(client: viser.ClientHandle, keys: SessionKeys | None, participant_id: int) -> None:
    """Give the page a per-connection session key instead of the invite token (the page's
    script, ``client/navstudy.js``, keeps it for a reload of the tab and strips the token from
    the address bar). Call it after any ``gui.reset()`` of the screen being built: the page
    takes the key as soon as it appears."""
    if keys is not None:
        client.gui.add_html(f'<div id="navstudy-session" data-key='
                            f'"{keys.issue(participant_id)}" hidden></div>')
