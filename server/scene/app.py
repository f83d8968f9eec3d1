"""The participant scene server: a viser server beside the API, in the same process.

viser runs its own thread and event loop on its own port (it cannot be mounted into FastAPI).
Each connecting client is identified by the invite token in its websocket path, or by the
per-connection session key its page got once identified (:mod:`server.scene.keys`), or asked
for its code; a withdrawn participant or an expired invite gets the "link no longer valid"
screen; the others get their own :class:`~server.scene.session.DemoSession`, or the
evaluation session at their second appointment. Nothing is put in the
shared scene, so an unknown visitor sees nothing of a study. The page is viser's with a small
override (:mod:`server.scene.client_page`): no developer panel, no token in the address bar.
"""

from __future__ import annotations

import logging
import threading

import viser

from server.db import session_scope
from server.models import Participant
from server.models.core import utcnow
from server.scene import evaluation as evaluation_scene
from server.scene import screens
from server.scene.client_page import viser_server
from server.scene.identity import session_key_from_path, token_from_path, websocket_path
from server.scene.keys import SessionKeys
from server.scene.session import DemoSession
from server.services import accounts, participants
from server.settings import Settings

log = logging.getLogger(__name__)


class ScenePortError(RuntimeError):
    """The scene server could not bind the port it was asked for."""


class SceneServer:
    """Start with :meth:`start`, stop with :meth:`stop` (also a context manager).

    Args:
        settings: where the database is.
        host: interface to bind; 127.0.0.1 unless a reverse proxy on another host needs more.
        port: the port; 0 picks a free one (tests).
        time_scale: replay speed-up (1.0 for participants; tests play faster).
    """

    def __init__(self, settings: Settings, *, host: str = "127.0.0.1", port: int = 8080,
                 time_scale: float = 1.0) -> None:
        self.settings, self.host, self.port, self.time_scale = settings, host, port, time_scale
        self.server: viser.ViserServer | None = None
        self.sessions: dict[int, DemoSession] = {}  # by viser client id (tests inspect them)
        self.keys = SessionKeys()
        self._lock = threading.Lock()

    def start(self) -> SceneServer:
        # Explicit host: viser's default 0.0.0.0 would expose the scene on every interface.
        server = viser_server(host=self.host, port=self.port,
                              page_dir=self.settings.data_dir / "scene-client")
        actual = server.get_port()
        if self.port != 0 and actual != self.port:
            # viser silently moves to port + 1 when the port is busy; invite links would break.
            server.stop()
            raise ScenePortError(f"scene port {self.port} on {self.host} is already in use "
                                 f"(viser moved to {actual}); free it or pass another "
                                 f"--scene-port")
        self.port = actual
        server.scene.set_up_direction("+z")
        # Shadows and the HDRI environment map make software-rendered WebGL (and weak laptops)
        # crawl: the map's pre-filtering alone took ~11 s before the first frame in headless
        # Chromium. The default lights are enough for boxes and cylinders.
        server.scene.configure_default_lights(cast_shadow=False)
        server.scene.configure_environment_map(None)
        # No share button: viser's share URL goes through an external service.
        server.gui.configure_theme(show_share_button=False, control_width="large")
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)
        self.server = server
        log.info("participant scene on http://%s:%d", self.host, actual)
        return self

    def stop(self) -> None:
        if self.server is None:
            return
        with self._lock:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        for s in sessions:
            s.close()
        self.server.stop()
        self.server = None

    def __enter__(self) -> SceneServer:
        return self.start() if self.server is None else self

    def __exit__(self, *_: object) -> None:
        self.stop()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def session_of(self, participant_id: int) -> list[DemoSession]:
        """The live sessions of a participant (one per open browser tab)."""
        with self._lock:
            return [s for s in self.sessions.values() if s.participant_id == participant_id]

    # -- clients -------------------------------------------------------------------------------
    def live_participant(self, *, token: str | None = None, key: str | None = None
                         ) -> int | None:
        """The participant an invite ``token`` or a session ``key`` names, if they may still
        take part: not withdrawn, and the invite within the study's lifetime
        (:func:`server.services.accounts.invite_expires_at`; a session key does not outlive
        it). None otherwise: the "link no longer valid" screen."""
        pid = self.keys.participant(key) if key else None
        if not token and pid is None:
            return None
        with session_scope(self.settings.db_url) as db:
            p = (participants.participant_for_token(db, token) if token
                 else db.get(Participant, pid))
            if p is None or p.withdrawn_at is not None:
                return None
            if accounts.invite_expires_at(db, participant=p, settings=self.settings) < utcnow():
                log.info("scene: the invite of participant %d has expired", p.id)
                return None
            return p.id

    def _connect(self, client: viser.ClientHandle) -> None:
        # A plain (thread-pool) callback: identification queries the database.
        assert self.server is not None
        path = websocket_path(self.server, client)
        token, key = token_from_path(path), session_key_from_path(path)
        session = DemoSession(client, self.settings.db_url, time_scale=self.time_scale,
                              keys=self.keys)
        with self._lock:
            self.sessions[client.client_id] = session
        try:
            if token is None and key is None:
                self._ask_code(session)
            else:
                self._start(session, self.live_participant(token=token, key=key))
        except Exception:
            log.exception("scene session of client %d failed to start", client.client_id)
            screens.message(client, "Something went wrong", "Please reload the page or "
                            "contact the experimenter.")

    def _start(self, session: DemoSession, participant_id: int | None) -> None:
        """The evaluation (or the pending screen) once at the second appointment, else the
        demonstration session; an unknown, withdrawn or expired link: the invalid screen."""
        if participant_id is None:
            session.invalid()
        elif not self._second_appointment(session.client, participant_id):
            with session_scope(self.settings.db_url) as db:
                participant = db.get(Participant, participant_id)
            if participant is None:
                session.invalid()
            else:
                session.start_for(participant)

    def _ask_code(self, session: DemoSession, error: str | None = None) -> None:
        def entered(code: str) -> None:
            if not code:
                self._ask_code(session, "Please enter your session code.")
                return
            self._start(session, self.live_participant(token=code))

        screens.session_code(session.client, entered, error)

    def _second_appointment(self, client: viser.ClientHandle, participant_id: int) -> bool:
        """The evaluation session (once opened) or the "next appointment pending" screen
        (demonstrations done, evaluation not open) takes the client: True; else False."""
        try:
            routed = evaluation_scene.route(client, self.settings.db_url, participant_id,
                                            keys=self.keys)
        except Exception:
            log.exception("evaluation session of client %d failed to start", client.client_id)
            screens.message(client, "Something went wrong", "Please reload the page or "
                            "contact the experimenter.")
            return True
        if routed is None:
            return False
        with self._lock:  # replaces the demonstration session made for this client
            self.sessions[client.client_id] = routed
        return True

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()
