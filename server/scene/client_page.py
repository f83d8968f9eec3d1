"""The participant page: viser 1.1.1's own client page with navstudy's small override.

viser has no switch for its developer panel (``configure_theme`` hides only the share button
and the logo), so the page viser serves gets two additions, both in ``server/scene/client/``:
a style that removes the panel's button, and a script that keeps the participant's websocket
path (invite token, then session key) out of the address bar. The page is viser's built
``index.html`` read from the installed package, so the override always matches the client it
patches; it refuses any other viser version, since it relies on that client's markup.

:func:`viser_server` is the ONE place that points viser's HTTP server at the patched page,
through private API pinned to that version (as :mod:`server.scene.identity` does for the
handshake path).
"""

from __future__ import annotations

import threading
from pathlib import Path

import viser
import viser._viser
import viser.infra

from server.scene.identity import VISER_VERSION

CLIENT_DIR = Path(__file__).parent / "client"
MARKER = "navstudy-override"
_construct = threading.Lock()


class ClientPageError(RuntimeError):
    """The installed viser is not the version the page override was written for."""


def patched_page(viser_html: str) -> str:
    """viser's ``index.html`` with navstudy's style and script at the end of its head."""
    if "</head>" not in viser_html:
        raise ClientPageError("viser's client page has no </head>; cannot add the override")
    css = (CLIENT_DIR / "navstudy.css").read_text(encoding="utf-8")
    js = (CLIENT_DIR / "navstudy.js").read_text(encoding="utf-8")
    extra = f'<style id="{MARKER}-css">{css}</style><script id="{MARKER}-js">{js}</script>'
    return viser_html.replace("</head>", extra + "</head>", 1)


def build_page(directory: Path) -> Path:
    """Write the patched page to ``directory/index.html`` and return the directory."""
    if viser.__version__ != VISER_VERSION:
        raise ClientPageError(f"viser {viser.__version__} is installed; the participant page "
                              f"override is written for viser {VISER_VERSION} (pin it)")
    source = Path(viser.__file__).parent / "client" / "build" / "index.html"
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "index.html").write_text(patched_page(source.read_text(encoding="utf-8")),
                                          encoding="utf-8")
    return directory


def viser_server(*, host: str, port: int, page_dir: Path) -> viser.ViserServer:
    """A ViserServer whose HTTP server serves ``page_dir`` instead of viser's build folder.

    viser 1.1.1 passes its build folder to ``infra.WebsockServer`` inside ``ViserServer()``,
    which also starts serving; the class is swapped for a subclass that serves ``page_dir``
    for the duration of the constructor only (under a lock: other threads see viser's own).
    """
    root = build_page(page_dir)

    class _PageServer(viser.infra.WebsockServer):
        def __init__(self, *args, **kwargs) -> None:
            kwargs["http_server_root"] = root
            super().__init__(*args, **kwargs)

    with _construct:
        original = viser._viser.infra.WebsockServer
        viser._viser.infra.WebsockServer = _PageServer
        try:
            return viser.ViserServer(host=host, port=port, verbose=False)
        finally:
            viser._viser.infra.WebsockServer = original
