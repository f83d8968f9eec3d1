"""Studies: create, list, get."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.errors import Conflict, Invalid
from server.models import TRAINING_PRESET_DEFAULT, Study
from server.models.scene_order import SCENE_ORDER_DEFAULT, StudySceneOrder
from server.services.audit import audit
from server.services.lookup import get_or_404
from server.services.training import check_preset
from study.conditions import OrderDesign
from study.protocol import DEMOS_PER_SCENARIO_DEFAULT, ProtocolError, check_demos_per_scenario


def create_study(db: Session, *, name: str, description: str = "",
                 demos_per_scenario: int = DEMOS_PER_SCENARIO_DEFAULT,
                 training_preset: str = TRAINING_PRESET_DEFAULT,
                 scene_order: str = SCENE_ORDER_DEFAULT, actor: str) -> Study:
    """Store a study; its jobs that name no preset train with ``training_preset``; its
    demonstration pairs come in ``scene_order`` (:mod:`server.scene.order`)."""
    name = name.strip()
    if not name:
        raise Invalid("name: must not be empty")
    try:
        check_demos_per_scenario(demos_per_scenario)
    except ProtocolError as err:
        raise Invalid(f"demos_per_scenario: {err}") from None
    check_preset(training_preset, field="training_preset")
    try:
        scene_order = OrderDesign(scene_order)
    except ValueError:
        raise Invalid(f"scene_order: one of {', '.join(OrderDesign)}, got "
                      f"{scene_order!r}") from None
    if db.scalar(select(Study).where(Study.name == name)):
        raise Conflict(f"a study named {name!r} already exists")
    study = Study(name=name, description=description,
                  demos_per_scenario=demos_per_scenario, training_preset=training_preset)
    db.add(study)
    db.flush()
    db.add(StudySceneOrder(study_id=study.id, design=scene_order))
    audit(db, actor=actor, action="study.create", record_type="study", record_id=study.id)
    db.commit()
    return study


def list_studies(db: Session) -> list[Study]:
    return list(db.scalars(select(Study).order_by(Study.id)))


def get_study(db: Session, study_id: int) -> Study:
    return get_or_404(db, Study, study_id)
