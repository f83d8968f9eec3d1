"""Settings: one pydantic-settings class, environment prefix ``NAVSTUDY_``."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Where navstudy keeps its data and how it is reached.

    ``NAVSTUDY_DATABASE_URL`` (any SQLAlchemy URL; default SQLite in the data dir),
    ``NAVSTUDY_DATA_DIR`` (default ``./var``), ``NAVSTUDY_REDIS_URL`` (use a Redis queue shared by
    several machines instead of the SQLite queue), ``NAVSTUDY_PUBLIC_URL`` (base of invite links),
    ``NAVSTUDY_SCENE_PORT`` (port of the participant scene).
    """

    model_config = SettingsConfigDict(env_prefix="NAVSTUDY_", extra="ignore", frozen=True)

    data_dir: Path = Path("var")
    database_url: str | None = None
    redis_url: str | None = None
    public_url: str = "http://127.0.0.1:8000"
    scene_url: str = "http://127.0.0.1:8080"
    # experimenter login tokens always expire after this (there are no everlasting tokens)
    token_ttl_hours: float = Field(default=12.0, gt=0, le=24 * 30)
    # a participant's invite link lives this many days from its creation unless the study sets
    # its own lifetime: long enough for the demonstration and the evaluation appointments
    invite_ttl_days: float = Field(default=60.0, gt=0)
    # login throttling: failures counted over a sliding window, per username and per client
    login_window_s: float = Field(default=600.0, gt=0)
    login_max_failures_user: int = Field(default=10, ge=1)
    login_max_failures_client: int = Field(default=50, ge=1)
    # largest request body (bytes) of a JSON route; the stroke route allows its point cap
    max_body_bytes: int = Field(default=64 * 1024, ge=1024)
    # readiness: free space the data directory needs
    min_free_disk_mb: int = Field(default=200, ge=0)
    # start on a missing database (create it) only when told to: a vanished data directory must
    # not silently become a new empty study database (`make run` passes --create-db)
    create_db: bool = False
    # stroke processing runs in this many processes beside the API (None: cores - 1, at least
    # 1; 0: in the request's own thread, as before, kept for `navstudy bench api`'s baseline)
    stroke_processes: int | None = Field(default=None, ge=0, le=256)

    @property
    def db_url(self) -> str:
        return self.database_url or f"sqlite:///{(self.data_dir / 'navstudy.db').resolve()}"

    @property
    def policy_dir(self) -> Path:
        return self.data_dir / "policies"

    @property
    def queue_path(self) -> Path:
        return self.data_dir / "queue.db"


@lru_cache
def get_settings() -> Settings:
    return Settings()
