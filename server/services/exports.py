"""A study's data as standard exports: answers long and wide, demonstrations, Minari.

Exports are built on request from the database and never stored by the server (a Minari
dataset is written to a temporary folder under the data dir, zipped into memory and the folder
removed). A withdrawn participant's rows are deleted on withdrawal; the queries here also
exclude any participant marked withdrawn, so no export can hold them.

The queries are here; the tables themselves, their columns and their CSV and JSON forms are
:mod:`study.tables`' (the long table: :data:`study.tables.ANSWER_COLUMNS`, some not recorded
yet: :data:`study.tables.NOT_RECORDED`).
"""

from __future__ import annotations

import dataclasses
import io
import os
import shutil
import tempfile
import threading
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import pandas as pd
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.errors import Invalid
from server.models import Demonstration, Participant, StudySession, SurveyResponse
from server.services.demos import unpack_transitions
from server.services.studies import get_study
from server.settings import Settings
from sim.layout import layout_hash
from study.descriptives import WIDE_NOTE, aggregate, item_polarity, wide_scores
from study.tables import NOT_RECORDED, survey_long, to_csv, to_records

DEMO_COLUMNS = ("participant", "demonstration_id", "layout", "scenario", "kept", "view",
                "processing_version", "n_transitions", "length_m", "duration_s",
                "mean_speed_mps", "min_human_distance_m", "max_deviation_m", "n_executions",
                "time")
Table = Literal["answers-long", "answers-wide", "demonstrations", "evaluation-episodes"]
TABLES: tuple[str, ...] = get_args(Table)
# Minari reads MINARI_DATASETS_PATH from the environment on every call; one export at a time
# may point it at its own folder.
_MINARI_LOCK = threading.Lock()


def _active(study_id: int):
    return (Participant.study_id == study_id) & Participant.withdrawn_at.is_(None)


def answer_rows(db: Session, *, study_id: int) -> list[dict[str, Any]]:
    """Every answer of a study's (non-withdrawn) participants, oldest first.

    One dict per answer with the keys of :data:`study.tables.ANSWER_COLUMNS`.
    """
    from server.models.evaluation import EvaluationRating, EvaluationRatingResponse

    get_study(db, study_id)
    # an answer given in the evaluation session carries its rating's label, position and
    # episodes; one given elsewhere (REST, another questionnaire) has none
    q = (select(SurveyResponse, Participant.code, StudySession.kind, EvaluationRating)
         .join(Participant, Participant.id == SurveyResponse.participant_id)
         .outerjoin(StudySession, StudySession.id == SurveyResponse.session_id)
         .outerjoin(EvaluationRatingResponse,
                    EvaluationRatingResponse.response_id == SurveyResponse.id)
         .outerjoin(EvaluationRating, EvaluationRating.id == EvaluationRatingResponse.rating_id)
         .where(_active(study_id))
         .order_by(SurveyResponse.id))
    rows = []
    for r, code, kind, rating in db.execute(q):
        polarity, _ = item_polarity(r.questionnaire, r.item)
        rows.append({"participant": code, "questionnaire": r.questionnaire, "item": r.item,
                     "polarity": polarity, "score": r.score, "condition": r.condition,
                     "label_shown": rating.label if rating else None,
                     "position": rating.position if rating else None,
                     "session_id": r.session_id, "session_kind": kind,
                     "episodes_rated": len(rating.episodes_rated) if rating else None,
                     "time": r.created_at.isoformat()})
    return rows


def long_table(db: Session, *, study_id: int) -> pd.DataFrame:
    """The long answer table as a DataFrame (the input of ``navstudy analyze --answers``)."""
    return survey_long(answer_rows(db, study_id=study_id))


def wide_table(db: Session, *, study_id: int) -> pd.DataFrame:
    """Participants x (questionnaire, condition, item), repeated ratings averaged
    (:data:`study.descriptives.WIDE_NOTE`)."""
    long = long_table(db, study_id=study_id)
    if long.empty:
        return pd.DataFrame({"participant": pd.Series(dtype=object)})
    return wide_scores(aggregate(long))


def demonstration_rows(db: Session, *, study_id: int) -> list[dict[str, Any]]:
    """One row per demonstration (kept or not) with its processing summary."""
    get_study(db, study_id)
    q = (select(Demonstration, Participant.code)
         .join(Participant, Participant.id == Demonstration.participant_id)
         .where(_active(study_id)).order_by(Demonstration.id))
    rows = []
    for d, code in db.execute(q):
        s = d.summary or {}
        rows.append({"participant": code, "demonstration_id": d.id, "layout": d.layout,
                     "scenario": d.scenario, "kept": d.kept, "view": d.view,
                     "processing_version": d.processing_version,
                     "n_transitions": d.n_transitions,
                     **{k: s.get(k) for k in DEMO_COLUMNS[8:-1]},
                     "time": d.created_at.isoformat()})
    return rows


def table(db: Session, *, study_id: int, name: str) -> pd.DataFrame:
    """One of :data:`TABLES` as a DataFrame.

    Raises:
        Invalid: an unknown table name.
    """
    if name == "answers-long":
        return long_table(db, study_id=study_id)
    if name == "answers-wide":
        return wide_table(db, study_id=study_id)
    if name == "demonstrations":
        return pd.DataFrame(demonstration_rows(db, study_id=study_id), columns=list(DEMO_COLUMNS))
    if name == "evaluation-episodes":
        from server.services.evaluation import EPISODE_COLUMNS, episode_rows

        get_study(db, study_id)
        rows = episode_rows(db, study_id=study_id)
        return pd.DataFrame(rows) if rows else pd.DataFrame(columns=list(EPISODE_COLUMNS))
    raise Invalid(f"table: one of {', '.join(TABLES)}, got {name!r}")


def table_note(name: str) -> str:
    """What a table's rows and columns are (the wide table's aggregation included)."""
    return {"answers-long": "one row per answer; recorded for answers given in the evaluation "
                            "session, empty where not recorded yet (answers entered otherwise): "
                            + ", ".join(NOT_RECORDED),
            "answers-wide": WIDE_NOTE,
            "demonstrations": "one row per demonstration with its processing summary",
            "evaluation-episodes": "one row per stored evaluation episode: the condition "
                                   "(unblinded), the label shown, its position in the order, the "
                                   "controller's provenance and every trajectory metric"}[name]


def export_json(db: Session, *, study_id: int) -> dict[str, Any]:
    """Every table of a study as one JSON document, each with its note."""
    study = get_study(db, study_id)
    return {"study": {"id": study.id, "name": study.name},
            "tables": {name: {"note": table_note(name),
                              "rows": to_records(table(db, study_id=study_id, name=name))}
                       for name in TABLES},
            "not_recorded": list(NOT_RECORDED)}


def write_csv_tables(db: Session, *, study_id: int, out: Path) -> list[Path]:
    """The tables as ``<name>.csv`` files in the folder ``out`` (created)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in TABLES:
        path = out / f"{name}.csv"
        note = table_note(name) if name == "answers-wide" else None
        path.write_text(to_csv(table(db, study_id=study_id, name=name), note=note))
        paths.append(path)
    return paths


# -- Minari -------------------------------------------------------------------------------------
def dataset_id(study_id: int, layout: str) -> str:
    """The Minari id of a study's kept demonstrations in one layout."""
    return f"navstudy/study{study_id}-{layout}-demonstrations-v0"


@contextmanager
def minari_root(path: Path) -> Iterator[Path]:
    """``MINARI_DATASETS_PATH`` pointed at ``path`` for the block (never a home directory)."""
    with _MINARI_LOCK:
        before = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = str(path)
        try:
            yield path
        finally:
            if before is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = before


def _episodes(demo: Demonstration) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    """One episode per execution of a demonstration: (T + 1) observations, T steps."""
    t, execution = unpack_transitions(demo.transitions)
    for e in np.unique(execution):
        idx = np.flatnonzero(execution == e)  # stored execution-major, steps in order
        yield int(e), {"observations": np.concatenate([t.obs[idx], t.next_obs[idx[-1:]]]),
                       "actions": t.action[idx], "rewards": t.reward[idx],
                       "terminations": t.terminated[idx],
                       "truncations": np.zeros(idx.size, bool)}


def write_minari(db: Session, *, study_id: int, out: Path) -> list[dict[str, Any]]:
    """The kept demonstrations as Minari datasets under ``out``, one per layout.

    One episode per execution (the unshifted one and its shifted starts). Episode metadata:
    participant code, layout, layout hash, scenario, execution index, demonstration id and
    processing version; the reset options ``{"scenario": k}`` (the env's start for that
    scenario; the demonstration starts there, heading along the drawn path). The spaces are
    the env's (``gymnasium.make("navstudy/Nav-v0", layout=...)``), which
    ``recover_environment`` rebuilds.
    Load with ``MINARI_DATASETS_PATH=out`` and ``minari.load_dataset(id)``.

    Returns:
        per dataset: its id, layout, episode and step counts.

    Raises:
        Invalid: the study has no kept demonstrations, or ``out`` already holds a dataset of
            the same id.
    """
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    import sim

    study = get_study(db, study_id)
    q = (select(Demonstration, Participant.code)
         .join(Participant, Participant.id == Demonstration.participant_id)
         .where(_active(study_id), Demonstration.kept.is_(True)).order_by(Demonstration.id))
    by_layout: dict[str, list[tuple[Demonstration, str]]] = {}
    for d, code in db.execute(q):
        by_layout.setdefault(d.layout, []).append((d, code))
    if not by_layout:
        raise Invalid(f"study {study_id} has no kept demonstrations to export")
    out.mkdir(parents=True, exist_ok=True)
    made = []
    with minari_root(out):
        for layout, demos in by_layout.items():
            ds_id = dataset_id(study_id, layout)
            if (out / ds_id).exists():
                raise Invalid(f"{out / ds_id} already exists; export to an empty folder")
            spec = dataclasses.replace(gym.spec(sim.ENV_ID), kwargs={"layout": layout})
            buffers, metadata = [], []
            lhash = layout_hash(layout)
            for d, code in demos:
                for e, arrays in _episodes(d):
                    buffers.append(EpisodeBuffer(id=len(buffers), options={
                        "scenario": d.scenario}, **arrays))
                    metadata.append({"participant": code, "layout": layout,
                                     "layout_hash": lhash, "scenario": d.scenario,
                                     "execution": e, "demonstration_id": d.id,
                                     "processing_version": d.processing_version})
            ds = minari.create_dataset_from_buffers(
                ds_id, buffers, env=spec, eval_env=spec,
                algorithm_name="human demonstration (navstudy)", author="navstudy",
                author_email="navstudy@localhost",
                code_permalink="navstudy", description=(
                    f"Kept demonstrations of study {study.name!r} in layout {layout!r}: one "
                    f"episode per execution (the drawn path and its shifted starts); episode "
                    f"metadata names participant, scenario and execution."))
            ds.storage.update_episode_metadata(metadata, range(len(metadata)))
            made.append({"dataset_id": ds_id, "layout": layout, "layout_hash": lhash,
                         "episodes": len(buffers), "demonstrations": len(demos),
                         "steps": int(sum(len(b.rewards) for b in buffers))})
    return made


def minari_zip(db: Session, *, study_id: int, settings: Settings) -> bytes:
    """The Minari datasets of :func:`write_minari` as a zip in memory; nothing stays on disk."""
    scratch = settings.data_dir / "tmp"
    scratch.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix="minari-", dir=scratch))
    try:
        write_minari(db, study_id=study_id, out=folder)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for path in sorted(folder.rglob("*")):
                if path.is_file():
                    z.write(path, path.relative_to(folder))
        return buf.getvalue()
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def demographics_rows(db: Session, *, study_id: int) -> list[dict[str, Any]]:
    """The optional demographics of a study's participants who gave them (for the figure)."""
    get_study(db, study_id)
    q = (select(Participant.code, Participant.demographics).where(_active(study_id))
         .order_by(Participant.id))
    return [{"participant": code, **demo} for code, demo in db.execute(q) if demo]
