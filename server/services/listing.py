"""Paginated lists (issue 19 item 11): a participant's or a study's training jobs and policies.

Items come in id order (ids are never reused, so the order is the order of creation and a
page boundary never moves under an item already seen).
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from server.models import Participant, Policy, TrainingJob


def paginate(db: Session, query: Select, *, limit: int, offset: int) -> tuple[list[Any], int]:
    """One page of ``query``'s rows (ordered by the caller) and the total count."""
    total = db.scalar(select(func.count()).select_from(query.order_by(None).subquery()))
    return list(db.scalars(query.limit(limit).offset(offset))), total


def _owned_by(model: type, *, participant_id: int | None, study_id: int | None) -> Select:
    q = select(model)
    if participant_id is not None:
        q = q.where(model.participant_id == participant_id)
    if study_id is not None:
        q = q.join(Participant, Participant.id == model.participant_id).where(
            Participant.study_id == study_id)
    return q.order_by(model.id)


def list_jobs(db: Session, *, participant_id: int | None = None, study_id: int | None = None,
              limit: int, offset: int) -> tuple[list[TrainingJob], int]:
    return paginate(db, _owned_by(TrainingJob, participant_id=participant_id,
                                  study_id=study_id), limit=limit, offset=offset)


def list_policies(db: Session, *, participant_id: int | None = None,
                  study_id: int | None = None, limit: int,
                  offset: int) -> tuple[list[Policy], int]:
    return paginate(db, _owned_by(Policy, participant_id=participant_id, study_id=study_id),
                    limit=limit, offset=offset)
