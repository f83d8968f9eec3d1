"""What a study's participants go through, from the study's options
(:func:`server.services.membership.options`, set by the dashboard's create-study form): the
layouts they demonstrate in and watch in the evaluation, and the questionnaires they are asked.
The demonstration scene, the participant's progress and the evaluation all ask here, so a
study that chose only the room is the room everywhere.
"""

from __future__ import annotations

from sqlalchemy.orm import Session

from server.services import membership
from study.protocol import study_layouts


def chosen_layouts(db: Session, *, study_id: int) -> tuple[str, ...]:
    """The study's layouts, in order (:func:`study.protocol.study_layouts`): demonstrated in,
    and shown by an evaluation prepared now."""
    return study_layouts(membership.options(db, study_id=study_id).layouts)


def asks(db: Session, *, study_id: int, questionnaire: str) -> bool:
    """Whether the study asks ``questionnaire`` (none chosen, None or empty: all of them)."""
    chosen = membership.options(db, study_id=study_id).questionnaires
    return not chosen or questionnaire in chosen
