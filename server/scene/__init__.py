"""The participant's 3D scene (viser): demonstration session, drawing, replay, episode player.

- :mod:`~server.scene.app` — the scene server beside the API (:class:`SceneServer`).
- :mod:`~server.scene.identity` — the invite token from the websocket path.
- :mod:`~server.scene.session` — one participant's demonstration session.
- :mod:`~server.scene.drawing` — drawing a path with speeds on the floor.
- :mod:`~server.scene.player` — :class:`EpisodePlayer`, animating any stored trajectory.
- :mod:`~server.scene.world`, :mod:`~server.scene.screens`, :mod:`~server.scene.progress`,
  :mod:`~server.scene.geometry` — scene nodes, modals, progress from the DB, pure geometry.
"""

from server.scene.app import ScenePortError, SceneServer
from server.scene.player import EpisodePlayer

__all__ = ["SceneServer", "ScenePortError", "EpisodePlayer"]
