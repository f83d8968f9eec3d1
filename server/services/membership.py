"""Who may see and do what: study members (owner, member), admin accounts, and the audit of it.

One rule, used by the REST API (a router-wide dependency, :func:`check_route`) and the dashboard
pages alike:

- an **admin** account sees every study, creates accounts and assigns them to studies;
- a study's **owner** runs it, manages its members and withdraws its participants;
- a **member** runs it (participants, invites, demonstrations, training, results), but does not
  withdraw participants or change the membership;
- any other experimenter gets 403 for anything of the study (decision: 403 naming the study,
  not 404; a study's id is no secret, and "ask an admin" is the useful answer).

A record is traced to its study through its foreign keys (``participant_id`` → participant →
``study_id``), so a new table that hangs off a participant is covered without a new rule.
"""

from __future__ import annotations

from collections.abc import Mapping

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.errors import Conflict, Forbidden, Invalid, NotFound
from server.models import Base, Experimenter, Study
from server.models.membership import MemberRole, StudyMember, StudyOption
from server.services import accounts, studies
from server.services.audit import audit

ADMIN = "admin"
OWNER, MEMBER = MemberRole.OWNER.value, MemberRole.MEMBER.value
# the REST routes that need an owner (or admin) of the record's study, as (method, path);
# the path as its resource router declares it, without the API's /api/v1 prefix
API_PREFIX = "/api/v1"
OWNER_ROUTES = frozenset({("DELETE", "/participants/{participant_id}")})


def needs_owner(method: str, path: str) -> bool:
    """Whether this REST route (``path`` with or without /api/v1) needs an owner or admin."""
    return (method, path.removeprefix(API_PREFIX)) in OWNER_ROUTES
_TABLES = {m.class_.__tablename__: m.class_ for m in Base.registry.mappers}
# path parameters named after something other than their table
_ALIASES = {"demo_id": "demonstration", "job_id": "training_job", "session_id": "study_session"}


def table_of(param: str) -> str:
    """The table a path parameter's id refers to (``job_id`` → ``training_job``)."""
    return _ALIASES.get(param, param.removesuffix("_id"))


def actor(exp: Experimenter) -> str:
    return f"experimenter:{exp.id}"


def role_in(db: Session, *, experimenter: Experimenter, study_id: int) -> str | None:
    """``admin``, ``owner``, ``member`` or None (no access) for this study."""
    if experimenter.is_admin:
        return ADMIN
    return db.scalar(select(StudyMember.role).where(
        StudyMember.study_id == study_id, StudyMember.experimenter_id == experimenter.id))


def may_manage(role: str | None) -> bool:
    """Owner-level actions: withdraw participants, change the study's members."""
    return role in (ADMIN, OWNER)


def require(db: Session, *, experimenter: Experimenter, study_id: int,
            manage: bool = False) -> str:
    """The caller's role in the study, or 404 (no such study) / 403 (not a member, or a member
    where an owner is needed)."""
    if db.get(Study, study_id) is None:
        raise NotFound(f"study {study_id} not found")
    role = role_in(db, experimenter=experimenter, study_id=study_id)
    if role is None:
        raise Forbidden(f"{experimenter.username} is not a member of study {study_id}; an "
                        "admin can add you")
    if manage and not may_manage(role):
        raise Forbidden(f"only an owner of study {study_id} or an admin may do this")
    return role


def study_of(db: Session, param: str, value: int, _depth: int = 0) -> int | None:
    """The study a path parameter's record belongs to (``participant_id=7`` → its study), None
    when the record does not exist, or when ``param`` names no table that leads to a study."""
    if param == "study_id":
        return value
    model = _TABLES.get(table_of(param))
    if model is None or _depth > 4:
        return None
    row = db.get(model, value)
    if row is None:
        return None
    if hasattr(row, "study_id"):
        return row.study_id
    for column in model.__table__.columns:
        for fk in column.foreign_keys:
            parent = fk.column.table.name
            ref = getattr(row, column.key)
            if ref is not None and parent in _TABLES:
                found = study_of(db, f"{parent}_id", ref, _depth + 1)
                if found is not None:
                    return found
    return None


def known_param(param: str) -> bool:
    """Whether :func:`study_of` can trace this path parameter to a study (the auth-matrix test
    checks every route's parameters with it)."""
    if param == "study_id":
        return True
    model = _TABLES.get(table_of(param))
    if model is None:
        return False
    seen, todo = set(), [model.__table__]
    while todo:
        t = todo.pop()
        if "study_id" in t.c:
            return True
        seen.add(t.name)
        todo += [fk.column.table for c in t.columns for fk in c.foreign_keys
                 if fk.column.table.name not in seen]
    return False


def check_route(db: Session, *, experimenter: Experimenter, method: str, path: str,
                params: Mapping[str, str]) -> None:
    """403 unless the experimenter may use this REST route on these records; GETs of a study's
    records are audited as views."""
    seen: list[tuple[str, int, int]] = []  # (param, id, study) of every traced id
    for param, raw in params.items():
        if not param.endswith("_id") or not str(raw).isdigit() or int(raw) > 2**62:
            continue  # a malformed id: the route's own validation answers 422
        study_id = study_of(db, param, int(raw))
        if study_id is not None:  # None: no such record, the route answers 404 itself
            require(db, experimenter=experimenter, study_id=study_id,
                    manage=needs_owner(method, path))
            seen.append((param, int(raw), study_id))
    if seen and method == "GET":
        param, record_id, study_id = seen[-1]  # the most specific record of the path
        audit(db, actor=actor(experimenter), action="view", record_type=table_of(param),
              record_id=record_id, detail={"route": path, "study_id": study_id})
        db.commit()


def visible_studies(db: Session, *, experimenter: Experimenter) -> list[Study]:
    """Every study for an admin; the studies an experimenter is a member of otherwise."""
    q = select(Study).order_by(Study.id)
    if not experimenter.is_admin:
        q = q.join(StudyMember, StudyMember.study_id == Study.id).where(
            StudyMember.experimenter_id == experimenter.id)
    return list(db.scalars(q))


def create_study(db: Session, *, experimenter: Experimenter, **fields) -> Study:
    """A study (``studies.create_study``'s fields and checks) owned by its creator."""
    study = studies.create_study(db, actor=actor(experimenter), **fields)
    db.add(StudyMember(study_id=study.id, experimenter_id=experimenter.id, role=OWNER))
    audit(db, actor=actor(experimenter), action="study_member.add", record_type="study",
          record_id=study.id, detail={"experimenter_id": experimenter.id, "role": OWNER})
    db.commit()
    return study


def members(db: Session, *, study_id: int) -> list[tuple[Experimenter, str]]:
    rows = db.execute(select(Experimenter, StudyMember.role).join(
        StudyMember, StudyMember.experimenter_id == Experimenter.id).where(
        StudyMember.study_id == study_id).order_by(Experimenter.username))
    return [(e, r) for e, r in rows]


def set_member(db: Session, *, by: Experimenter, study_id: int, username: str,
               role: str | None) -> None:
    """Add an account to the study as ``role``, change its role, or (``role`` None) remove it.

    Owners and admins only; the last owner cannot be removed or demoted (someone must be able
    to manage the study).
    """
    require(db, experimenter=by, study_id=study_id, manage=True)
    if role is not None and role not in (OWNER, MEMBER):
        raise Invalid(f"role: one of {OWNER}, {MEMBER}, got {role!r}")
    exp = db.scalar(select(Experimenter).where(Experimenter.username == username.strip()))
    if exp is None:
        raise NotFound(f"no account named {username!r}")
    row = db.scalar(select(StudyMember).where(StudyMember.study_id == study_id,
                                              StudyMember.experimenter_id == exp.id))
    if row is not None and row.role == OWNER and role != OWNER:
        owners = db.scalars(select(StudyMember).where(StudyMember.study_id == study_id,
                                                      StudyMember.role == OWNER)).all()
        if len(owners) == 1:
            raise Conflict(f"{username} is the study's only owner; make another owner first")
    if role is None:
        if row is None:
            raise NotFound(f"{username} is not a member of study {study_id}")
        db.delete(row)
    elif row is None:
        db.add(StudyMember(study_id=study_id, experimenter_id=exp.id, role=role))
    else:
        row.role = role
    audit(db, actor=actor(by), action="study_member.remove" if role is None
          else "study_member.set", record_type="study", record_id=study_id,
          detail={"experimenter_id": exp.id, "role": role})
    db.commit()


def require_admin(experimenter: Experimenter) -> None:
    if not experimenter.is_admin:
        raise Forbidden("only an admin may manage accounts")


def create_account(db: Session, *, by: Experimenter, username: str, password: str,
                   admin: bool = False) -> Experimenter:
    """A new experimenter account (admins only), optionally an admin itself."""
    require_admin(by)
    exp = accounts.create_experimenter(db, username=username, password=password)
    exp.is_admin = admin
    audit(db, actor=actor(by), action="experimenter.create", record_type="experimenter",
          record_id=exp.id, detail={"admin": admin})
    db.commit()
    return exp


def set_admin(db: Session, *, username: str, admin: bool, by: Experimenter | None = None
              ) -> Experimenter:
    """Make an account an admin or not (``by`` None: the command line, on the server itself)."""
    if by is not None:
        require_admin(by)
    exp = db.scalar(select(Experimenter).where(Experimenter.username == username))
    if exp is None:
        raise NotFound(f"no account named {username!r}")
    exp.is_admin = admin
    audit(db, actor=actor(by) if by else "system", action="experimenter.admin",
          record_type="experimenter", record_id=exp.id, detail={"admin": admin})
    db.commit()
    return exp


def auto_train(db: Session, *, study_id: int) -> bool:
    row = db.scalar(select(StudyOption).where(StudyOption.study_id == study_id))
    return True if row is None else row.auto_train


def set_auto_train(db: Session, *, by: Experimenter, study_id: int, on: bool) -> None:
    require(db, experimenter=by, study_id=study_id)
    row = db.scalar(select(StudyOption).where(StudyOption.study_id == study_id))
    if row is None:
        db.add(StudyOption(study_id=study_id, auto_train=on))
    else:
        row.auto_train = on
    audit(db, actor=actor(by), action="study.auto_train", record_type="study",
          record_id=study_id, detail={"on": on})
    try:
        db.commit()
    except IntegrityError:
        db.rollback()
        raise Conflict("the option changed at the same time; reload") from None



def options(db: Session, *, study_id: int) -> StudyOption:
    """The study's dashboard options (the defaults when none were stored)."""
    row = db.scalar(select(StudyOption).where(StudyOption.study_id == study_id))
    return row or StudyOption(study_id=study_id, auto_train=True, layouts=None, consent_text="",
                              questionnaires=None)


def set_options(db: Session, *, by: Experimenter, study_id: int, condition_order: str,
                layouts: list[str], consent_text: str = "",
                questionnaires: list[str] | None = None) -> None:
    """Store what the create form asks beyond the study's REST fields: its condition order
    (on the study), layouts, consent text and questionnaires; each checked, 422 naming it."""
    from server.services.evaluation import set_condition_order
    from sim.layout import layout_names
    from study.conditions import parse_order_design
    from study.questionnaires import QUESTIONNAIRES

    require(db, experimenter=by, study_id=study_id)
    try:
        order = parse_order_design(condition_order)
    except ValueError as err:
        raise Invalid(f"condition_order: {err}") from None
    unknown = sorted(set(layouts) - set(layout_names()))
    if not layouts or unknown:
        raise Invalid(f"layouts: choose from {', '.join(layout_names())}"
                      + (f"; unknown: {', '.join(unknown)}" if unknown else ""))
    bad_q = sorted(set(questionnaires or ()) - set(QUESTIONNAIRES))
    if bad_q:
        raise Invalid(f"questionnaires: unknown {', '.join(bad_q)}")
    if len(consent_text) > 20_000:
        raise Invalid("consent_text: at most 20 000 characters")
    row = db.scalar(select(StudyOption).where(StudyOption.study_id == study_id))
    if row is None:
        row = StudyOption(study_id=study_id, auto_train=True)
        db.add(row)
    row.layouts, row.consent_text = list(layouts), consent_text
    row.questionnaires = list(questionnaires) if questionnaires else None
    audit(db, actor=actor(by), action="study.options", record_type="study", record_id=study_id,
          detail={"layouts": list(layouts)})
    db.commit()
    set_condition_order(db, study=db.get(Study, study_id), design=order.value, actor=actor(by))
