"""Study analysis commands: ``analyze`` (Table II, descriptives, figures) and ``export``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from ._app import JSON_OPT, CLIError, app, emit, note


def _read_answers(path: str):
    """The long answer CSV (the export's ``answers-long``; ``#`` lines are comments)."""
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise CLIError(f"--answers {path}: no such file")
    try:
        return pd.read_csv(p, comment="#", dtype={"condition": object})
    except (ValueError, UnicodeDecodeError) as err:
        raise CLIError(f"--answers {path}: not a readable CSV ({err})") from None


def _with_db(func, **kwargs: Any) -> Any:
    """``func(db, **kwargs)`` on the configured database; its errors become CLI errors."""
    from server.db import session_scope
    from server.errors import AppError
    from server.migrate import upgrade
    from server.settings import get_settings

    settings = get_settings()
    upgrade(settings.db_url)
    try:
        with session_scope(settings.db_url) as db:
            return func(db, **kwargs)
    except AppError as err:
        raise CLIError(err.message) from None


def _columns(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]


def _num(v: float | None, fmt: str = ".2f") -> str:
    return "" if v is None else format(v, fmt)


def print_analysis(data: dict[str, Any]) -> None:
    """Table II's layout, the settings in one paragraph, and the descriptives."""
    s = data["settings"]
    t2 = data["table_ii"]
    print(f"{data['questionnaire']}: paired Wilcoxon signed-rank tests, "
          f"n = {data['n_participants']} participants")
    print(f"cells: z ({t2['correction']}-adjusted p over {s['family_size']} tests, family "
          f"{s['family']}); * p < .05  ** p < .01  *** p < .001; (R) reverse-keyed, raw z")
    print()
    for line in _columns(t2["cells"]):
        print(f"  {line}")
    print()
    print(f"settings: zero method {s['zero_method']}; {s['z']}; {s['p']}; alpha {s['alpha']}; "
          f"{s['aggregation']}; scipy {s['software']['scipy']}")
    print(f"small-sample p: {s['small_sample_p']}")
    if data["repeated_ratings"]:
        print(f"repeated ratings averaged: {len(data['repeated_ratings'])} participant x "
              f"condition x item cells")
    print()
    rows = [["item", "condition", "n", "mean", "SD", "SEM", "median", "IQR"]]
    for d in data["descriptives"]:
        rows.append([d["item"] + (" (R)" if d["polarity"] == "reverse" else ""),
                     d["condition"] or "", str(d["n"]), _num(d["mean"]), _num(d["sd"]),
                     _num(d["sem"]), _num(d["median"], "g"),
                     f"{_num(d['q1'], 'g')}-{_num(d['q3'], 'g')}"])
    print("descriptives (per-participant scores; SEM = SD / sqrt(n); IQR = Q1-Q3):")
    for line in _columns(rows):
        print(f"  {line}")


def _plots(directory: str, long, data: dict[str, Any], demographics: list[dict],
           episodes: list[dict]) -> list[Path]:
    import pandas as pd

    from study.figures import (
        demographics_figure,
        likert_figure,
        metrics_figure,
        save_figure,
        table_ii_figure,
    )

    paths = save_figure(likert_figure(long, questionnaire=data["questionnaire"]), directory,
                        f"likert_{data['questionnaire']}")
    paths += save_figure(table_ii_figure(data, correction=data["table_ii"]["correction"]),
                         directory, f"table_ii_{data['questionnaire']}")
    others = set(long["questionnaire"]) & {"demo_interface"}
    for q in sorted(others):
        paths += save_figure(likert_figure(long, questionnaire=q), directory, f"likert_{q}")
    if demographics:
        paths += save_figure(demographics_figure(demographics), directory, "demographics")
    if episodes:
        paths += save_figure(metrics_figure(pd.DataFrame(episodes)), directory,
                             "trajectory_metrics")
    return paths


@app.command()
def analyze(
    study: Annotated[int | None, typer.Option(help="study id in the database")] = None,
    answers: Annotated[str | None, typer.Option(metavar="FILE.csv",
                                                help="the long answer CSV of an export")]
    = None,
    family: Annotated[Literal["item", "all"], typer.Option(
        help="adjust p over each item's 3 tests, or over all items' tests")] = "item",
    zero_method: Annotated[Literal["wilcox", "pratt"], typer.Option(
        help="drop zero differences (wilcox) or rank them first (pratt)")] = "wilcox",
    questionnaire: Annotated[Literal["evaluation", "real_robot"], typer.Option()]
    = "evaluation",
    correction: Annotated[Literal["bonferroni", "holm"], typer.Option(
        help="the adjusted p the table shows (the JSON has both)")] = "bonferroni",
    alpha: Annotated[float, typer.Option(min=0.0, max=1.0)] = 0.05,
    seed: Annotated[int, typer.Option(min=0, help="the permutation p's seed")] = 0,
    json: Annotated[bool, JSON_OPT] = False,
    plot: Annotated[str | None, typer.Option(metavar="DIR",
                                             help="write the figures (PNG and SVG) here")]
    = None,
) -> None:
    """Table II (z, adjusted p, stars) and the descriptives of a study's answers."""
    from server.services.analysis import analyze_answers
    from study.statistics import TestSettings

    if (study is None) == (answers is None):
        raise CLIError("give exactly one of --study ID or --answers FILE.csv")
    try:
        settings = TestSettings(zero_method=zero_method, family=family, alpha=alpha, seed=seed)
    except ValueError as err:
        raise CLIError(str(err)) from None
    demographics: list[dict] = []
    episodes: list[dict] = []
    if answers is not None:
        long = _read_answers(answers)
        source = {"answers": str(Path(answers).resolve())}
    else:
        from server.services import exports
        from server.services.studies import get_study

        long = _with_db(lambda db: (get_study(db, study),
                                    exports.long_table(db, study_id=study))[1])
        demographics = _with_db(exports.demographics_rows, study_id=study)
        if plot:
            from server.services.evaluation import episode_rows

            episodes = _with_db(episode_rows, study_id=study)
        source = {"study_id": study}
    try:
        data = analyze_answers(long, questionnaire=questionnaire, settings=settings,
                               correction=correction)
    except ValueError as err:
        where = f"study {study}" if study is not None else answers
        raise CLIError(f"{where}: {err}") from None
    data = {"source": source, **data}
    if plot:
        written = _plots(plot, long, data, demographics, episodes)
        note(f"figures: {', '.join(str(p) for p in written)}")
    if json:
        emit(data)
        return
    print_analysis(data)


@app.command("export")
def export(
    study: Annotated[int, typer.Option(help="study id")],
    out: Annotated[str, typer.Option(metavar="PATH", help=(
        "csv: a folder for the tables; json: a file; minari: a folder of datasets (use it as "
        "MINARI_DATASETS_PATH)"))],
    format: Annotated[Literal["csv", "json", "minari"], typer.Option()] = "csv",  # noqa: A002
    json: Annotated[bool, JSON_OPT] = False,
) -> None:
    """Export a study: answers long and wide, demonstrations (CSV/JSON), or Minari datasets."""
    import json as json_lib

    from server.services import exports

    path = Path(out)
    if format == "json":
        if path.is_dir():
            raise CLIError(f"--out {out}: a folder; the JSON export is one file")
        doc = _with_db(exports.export_json, study_id=study)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json_lib.dumps(doc, indent=2))
        result: dict[str, Any] = {"format": "json", "files": [str(path)]}
    elif format == "csv":
        if path.is_file():
            raise CLIError(f"--out {out}: a file; the CSV export writes a folder of tables")
        files = _with_db(exports.write_csv_tables, study_id=study, out=path)
        result = {"format": "csv", "files": [str(p) for p in files]}
    else:
        if path.is_file():
            raise CLIError(f"--out {out}: a file; Minari datasets are folders")
        made = _with_db(exports.write_minari, study_id=study, out=path)
        result = {"format": "minari", "minari_datasets_path": str(path.resolve()),
                  "datasets": made}
    if json:
        emit(result)
        return
    if format == "minari":
        for d in result["datasets"]:
            print(f"{d['dataset_id']}: {d['episodes']} episodes ({d['demonstrations']} kept "
                  f"demonstrations), {d['steps']} steps")
        print(f"load with MINARI_DATASETS_PATH={result['minari_datasets_path']} and "
              f"minari.load_dataset(id)")
    else:
        for f in result["files"]:
            print(f)
