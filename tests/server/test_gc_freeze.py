"""Issue 19, item 14: the API process keeps what its start-up built out of the cyclic garbage
collector, whose full collections walked those ~300 000 objects with every request stopped
(30-300 ms each on this machine; the bench's outliers)."""

from __future__ import annotations

import gc
from pathlib import Path

from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import Settings


def test_the_app_freezes_what_start_up_built_for_its_lifetime(tmp_path: Path) -> None:
    gc.unfreeze()  # (an app started earlier in this process may have frozen its own)
    app = create_app(Settings(data_dir=tmp_path, database_url=None, redis_url=None))
    tracked = len(gc.get_objects())
    assert gc.get_freeze_count() == 0
    with TestClient(app) as client:
        frozen = gc.get_freeze_count()
        assert frozen >= 0.9 * tracked, (frozen, tracked)
        # the collector no longer walks them: the app's routes are not among what it tracks
        walked = {id(o) for o in gc.get_objects()}
        assert id(app.router) not in walked and id(app.router.routes) not in walked
        assert len(walked) < 0.1 * tracked, (len(walked), tracked)
        assert client.get("/healthz").status_code == 200
    assert gc.get_freeze_count() == 0  # handed back when the app stops
    assert id(app.router.routes) in {id(o) for o in gc.get_objects()}
