"""The one way a service fetches a row by id: the row, or ``NotFound`` ("policy 7 not found")."""

from __future__ import annotations

from typing import TypeVar

from sqlalchemy.orm import Session

from server.errors import NotFound
from server.models import Base

Row = TypeVar("Row", bound=Base)
MAX_ID = 2**31 - 1  # the largest id any table can hold, on every database


def get_or_404(db: Session, model: type[Row], record_id: int, *, what: str | None = None,
               participant_id: int | None = None) -> Row:
    """The ``model`` row with this id, or ``NotFound`` naming it (``what``, default the table).

    With ``participant_id``, another participant's row is not found either, so a participant
    cannot even learn that it exists.
    """
    # ids are INTEGER columns: 32-bit on PostgreSQL, which refuses a larger bound value outright
    row = db.get(model, record_id) if 0 < record_id <= MAX_ID else None
    if row is None or (participant_id is not None and row.participant_id != participant_id):
        raise NotFound(f"{what or model.__tablename__.replace('_', ' ')} {record_id} not found")
    return row
