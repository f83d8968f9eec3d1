"""Database models (SQLAlchemy 2.0, typed ``Mapped`` columns), one module per domain.

``core`` holds the base, the study, accounts, participants, sessions, demonstrations, training,
surveys and the audit log. Every other module of this package is imported here, so that
``Base.metadata`` (migrations, ``create_all``) always holds every table without a list to keep
in step; import a domain's models from its own module (``server.models.<domain>``).
"""

from __future__ import annotations

import importlib
import pkgutil

from server.models.core import *  # noqa: F403
from server.models.core import __all__ as _core_all

for _module in pkgutil.iter_modules(__path__):  # noqa: F405 (the package path, not a star name)
    if _module.name != "core":
        importlib.import_module(f"{__name__}.{_module.name}")

__all__ = list(_core_all)
