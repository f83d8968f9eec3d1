"""Settings: one pydantic-settings class, environment prefix ``NAVSTUDY_``."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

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
    token_ttl_hours: float = 12.0  # experimenter login tokens expire after this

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
