"""Who is connecting: the invite token read from the websocket path.

The page's query string never reaches the server, so an invite URL carries the token in the
websocket path (``?websocket=ws://host:port/p/<token>``, see
``server.services.participants.invite_url``). Once connected, the scene gives the page a
per-connection session key instead (:mod:`server.scene.keys`), and a reload of that tab
connects with ``/s/<key>``.
viser 1.1.1 has no public API for the handshake path; :func:`websocket_path` is the ONE place
that reads it through viser's private attributes, pinned to that version.
"""

from __future__ import annotations

import logging
import re

import viser

VISER_VERSION = "1.1.1"  # the private attributes below are checked against this release
TOKEN_RE = re.compile(r"^/p/([A-Za-z0-9_-]{8,200})/?$")
SESSION_KEY_RE = re.compile(r"^/s/([A-Za-z0-9_-]{16,64})/?$")

log = logging.getLogger(__name__)


def websocket_path(server: viser.ViserServer, client: viser.ClientHandle) -> str | None:
    """The HTTP path of ``client``'s websocket handshake, or None if it cannot be read.

    viser 1.1.1: ``ViserServer._websock_server`` is the ``WebsockServer``; its
    ``_live_connections[client_id]`` is the ``websockets`` ``ServerConnection``, registered
    before the connect callbacks run, whose ``request.path`` is the handshake path.
    """
    if viser.__version__ != VISER_VERSION:
        # Private API may have moved; still try, but say why identification might fail.
        log.warning("viser %s is installed; websocket_path() was written for viser %s",
                    viser.__version__, VISER_VERSION)
    try:
        connection = server._websock_server._live_connections.get(client.client_id)
        request = None if connection is None else connection.request
        return None if request is None else str(request.path)
    except AttributeError:
        log.exception("cannot read the websocket path from viser %s", viser.__version__)
        return None


def token_from_path(path: str | None) -> str | None:
    """The invite token in a websocket path ``/p/<token>`` (query string ignored), or None."""
    if not path:
        return None
    m = TOKEN_RE.match(path.partition("?")[0])
    return m.group(1) if m else None


def session_key_from_path(path: str | None) -> str | None:
    """The per-connection session key in a websocket path ``/s/<key>``, or None."""
    if not path:
        return None
    m = SESSION_KEY_RE.match(path.partition("?")[0])
    return m.group(1) if m else None
