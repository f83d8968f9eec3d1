"""A study's analysis: the paired tests and descriptives of :mod:`study.statistics` on the
answers of its (non-withdrawn) participants, as the long export holds them."""

from __future__ import annotations

from typing import Any

import pandas as pd
from sqlalchemy.orm import Session

from server.errors import Invalid
from server.services.exports import demographics_rows, long_table
from server.services.studies import get_study
from study.conditions import Condition
from study.statistics import Correction, SurveyAnalysis, TestSettings, analyze_survey, table_ii


def analyze_answers(long: pd.DataFrame, *, questionnaire: str = "evaluation",
                    settings: TestSettings | None = None,
                    correction: Correction = "bonferroni") -> dict[str, Any]:
    """The analysis of a long answer table as JSON, with Table II's cells.

    Raises:
        ValueError: bad answers or none of ``questionnaire`` (the CLI and the API say which).
    """
    result: SurveyAnalysis = analyze_survey(long, questionnaire=questionnaire, settings=settings)
    data = result.to_dict()
    data["table_ii"] = {"correction": correction, "cells": table_ii(data, correction=correction)}
    return data


def analyze_study(db: Session, *, study_id: int, questionnaire: str = "evaluation",
                  settings: TestSettings | None = None,
                  correction: Correction = "bonferroni") -> dict[str, Any]:
    """Table II of a study, with its descriptives and settings (422 when it has no answers of
    ``questionnaire`` with conditions)."""
    study = get_study(db, study_id)
    long = long_table(db, study_id=study_id)
    try:
        data = analyze_answers(long, questionnaire=questionnaire, settings=settings,
                               correction=correction)
    except ValueError as err:
        raise Invalid(f"study {study_id}: {err}") from None
    return {"study": {"id": study.id, "name": study.name}, **data}


FIGURES = ("likert-evaluation", "likert-real_robot", "likert-demo_interface", "table-ii",
           "demographics", "trajectory-metrics")


def figure(db: Session, *, study_id: int, name: str, fmt: str = "png",
           settings: TestSettings | None = None) -> bytes:
    """One of :data:`FIGURES` of a study as PNG or SVG bytes, drawn on request.

    Raises:
        Invalid: an unknown figure or format, or no data to draw it from.
    """
    import io

    from study.figures import (
        FORMATS,
        demographics_figure,
        likert_figure,
        metrics_figure,
        table_ii_figure,
    )

    if name not in FIGURES:
        raise Invalid(f"figure: one of {', '.join(FIGURES)}, got {name!r}")
    if fmt not in FORMATS:
        raise Invalid(f"format: one of {', '.join(FORMATS)}, got {fmt!r}")
    get_study(db, study_id)
    try:
        if name == "table-ii":
            fig = table_ii_figure(analyze_study(db, study_id=study_id, settings=settings))
        elif name == "demographics":
            fig = demographics_figure(demographics_rows(db, study_id=study_id))
        elif name == "trajectory-metrics":
            from server.services.evaluation import episode_rows

            fig = metrics_figure(pd.DataFrame(episode_rows(db, study_id=study_id)))
        else:
            fig = likert_figure(long_table(db, study_id=study_id),
                                questionnaire=name.removeprefix("likert-"))
    except ValueError as err:
        raise Invalid(f"study {study_id}: {err}") from None
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=130)
    return buf.getvalue()


# -- the navigation metrics of the evaluation episodes (issue 15: Fig. 4 e-g's tests) -----------
def analyze_episode_metrics(db: Session, *, study_id: int,
                            settings: TestSettings | None = None) -> dict[str, Any]:
    """The paired tests of :func:`study.statistics.compare_pairs` on each navigation metric
    (:mod:`server.services.episode_metrics`), per layout: the three condition pairs, and the
    participant's demonstrations against Ours. A participant's score is the mean over the
    layout's scenarios (and demonstrations), as ``aggregation`` says.

    Decision: the family of the Bonferroni/Holm adjustment is one metric in one layout, its 4
    tests (the 3 condition pairs and demos-Ours): the more conservative of the readings of the
    paper, which reports the demos-Ours comparison beside the three approaches.
    """
    import dataclasses

    from server.services.episode_metrics import DEMOS, METRICS, metric_rows
    from study.statistics import PAIRS, bonferroni, compare_pairs, holm, software_versions

    get_study(db, study_id)
    settings = settings or TestSettings()
    rows = pd.DataFrame(metric_rows(db, study_id=study_id))
    pairs = (*PAIRS, (DEMOS, Condition.OWN_POLICY.value))
    out = []
    if not rows.empty:
        for layout, part in rows.groupby("layout", sort=True):
            for metric in METRICS:
                matrix = part.pivot_table(index="participant", columns="condition",
                                          values=metric, aggfunc="mean")
                tests = compare_pairs(matrix, pairs=pairs, settings=settings)
                ps = [t["p"] for t in tests]
                for t, pb, ph in zip(tests, bonferroni(ps), holm(ps), strict=True):
                    out.append({"layout": layout, "metric": metric, **t, "family_size": len(ps),
                                "p_bonferroni": pb, "p_holm": ph})
    return {"study_id": study_id, "tests": out,
            "aggregation": "per participant, layout and condition: the mean over its scenarios "
                           "(for demos: over its kept demonstrations)",
            "family": f"per layout and metric: its {len(pairs)} pairs",
            "frechet_to_demos": "mean discrete Fréchet distance to the participant's kept "
                                "demonstrations of the scenario (a demonstration: to the others)",
            "settings": dataclasses.asdict(settings), "software": software_versions()}
