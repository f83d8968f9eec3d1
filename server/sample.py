"""The sample study for newcomers (`make run`): the two personas as participants, with their
demonstrations. ("demo" means a demonstration in navstudy; this is the *sample* study.)
"""

from __future__ import annotations

import json
import secrets
from pathlib import Path

from sqlalchemy import select

from demos.personas import PERSONAS, persona_strokes
from server.db import session_scope
from server.models import Experimenter, Study
from server.services import accounts, demos, membership, participants, studies
from server.settings import Settings
from sim.files import atomic_write

SAMPLE_STUDY = "Sample study (synthetic participants)"
SAMPLE_USER = "sample"
TRY_STUDY = "Sample study: try the participant's side"


def _fresh_participant(db, settings: Settings) -> dict:
    """A participant who has not consented yet, so a newcomer can try the whole session.

    (decision) In a study of its own, beside the personas' study, so that what a newcomer draws
    never mixes with the synthetic participants the sample analyses are about. A new one is
    made once the last has consented, so each run of ``make run`` offers a fresh one.
    """
    from server.services.participants import invite_url

    study = db.scalar(select(Study).where(Study.name == TRY_STUDY))
    if study is None:
        study = studies.create_study(db, name=TRY_STUDY, actor="system", description=(
            "Open the printed invite link to take part as a participant would: consent, "
            "instructions, drawing, replay, questionnaire."), training_preset="fast")
    fresh = next((p for p in participants.list_participants(db, study.id)
                  if p.consent_at is None), None)
    if fresh is None:
        fresh, token = participants.create_participant(db, study_id=study.id, actor="system")
    else:
        token = participants.new_invite_token(db, participant=fresh)
    return {"id": fresh.id, "code": fresh.code, "study_id": study.id,
            "persona": "new participant, not yet consented",
            "invite_url": invite_url(settings, token)}


def seed_sample(settings: Settings) -> dict:
    """Create (once) the sample experimenter, study, persona participants and their demos.

    Returns what a newcomer needs: the login, and one invite URL per participant, the last for
    a participant who has not consented yet. Re-running keeps the existing study and issues a
    fresh password and fresh invite links (and a new unconsented participant if needed).
    """
    from server.services.participants import invite_url

    password = secrets.token_urlsafe(9)
    out: dict = {"username": SAMPLE_USER, "password": password, "participants": []}
    with session_scope(settings.db_url) as db:
        exp = db.scalar(select(Experimenter).where(Experimenter.username == SAMPLE_USER))
        if exp is None:
            accounts.create_experimenter(db, username=SAMPLE_USER, password=password)
        else:
            from server.security import hash_password

            exp.password_hash = hash_password(password)
            db.commit()
        # the newcomer's account runs the sample study and may add colleagues (membership)
        membership.set_admin(db, username=SAMPLE_USER, admin=True)
        study = db.scalar(select(Study).where(Study.name == SAMPLE_STUDY))
        fresh = study is None
        if fresh:
            study = studies.create_study(db, name=SAMPLE_STUDY, actor="system", description=(
                "Two synthetic participants: front-curve passes in front of the human at about "
                "1 m, slowly; wall-follow keeps to the walls, 1.5 m or more away, faster."),
                # a newcomer's first policies train in minutes on a laptop, not in hours
                training_preset="fast")
        out["study_id"] = study.id
        for i, persona in enumerate(PERSONAS):
            code = f"P{i + 1:02d}"
            if fresh:
                participant, token = participants.create_participant(
                    db, study_id=study.id, code=code, actor="system")
                participants.record_consent(db, participant=participant)
                for layout in ("corridor", "room"):
                    for stroke in persona_strokes(persona, layout, seed=i):
                        demos.submit_demo(db, participant=participant, stroke=stroke)
            else:
                participant = next(p for p in participants.list_participants(db, study.id)
                                   if p.code == code)
                token = participants.new_invite_token(db, participant=participant)
            out["participants"].append({"id": participant.id, "code": code, "persona": persona,
                                        "invite_url": invite_url(settings, token)})
        out["fresh"] = _fresh_participant(db, settings)
    return out


def write_login(settings: Settings, info: dict) -> Path:
    """The sample study's login, written to a file only its owner can read (never printed:
    terminal scroll-back and service logs outlive the session)."""
    path = settings.data_dir / "sample-login.json"
    with atomic_write(path, "w", perms=0o600) as f:
        json.dump({"username": info["username"], "password": info["password"]}, f)
    return path
