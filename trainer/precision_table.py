"""bf16 against fp32: both personas x every layout x seeds, trained as stacked groups, with the
fidelity table (docs/decisions/bf16-precision.md).

``python -m trainer.precision_table --out DIR [--epochs N] [--seeds 0,1,2]`` trains, per
precision, every (persona, layout, seed) policy with :func:`trainer.many.train_many` (one
stacked group per layout), evaluates each with :func:`trainer.fidelity.evaluate_policy` and
prints one row per (persona, layout, precision): the seeds' mean and SD of every fidelity
column. A bf16 cell *matches* when every column's bf16 mean differs from the fp32 mean by at
most 2x the fp32 seed-to-seed SD; ``DIR/table.json`` holds every number.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

COLUMNS = ("success_demo_starts", "success_random_starts", "success_random_goals",
           "success_moved_human", "frechet_to_demos_m", "min_human_distance_error_m",
           "speed_profile_error_mps")


def matches(fp32: list[float], bf16: list[float]) -> bool:
    """The issue's rule: |mean(bf16) - mean(fp32)| <= 2 x SD(fp32 over seeds)."""
    return abs(np.mean(bf16) - np.mean(fp32)) <= 2.0 * np.std(fp32, ddof=1) + 1e-12


def precision_table(out: str | Path, *, epochs: int | None = None,
                    seeds: tuple[int, ...] = (0, 1, 2), layouts: tuple[str, ...] | None = None,
                    processes: int = 2, overrides: dict | None = None) -> dict:
    from demos.demoset import DemoSet
    from demos.personas import PERSONAS, persona_strokes
    from demos.processing import process_stroke
    from sim.layout import layout_names
    from trainer.artifacts import load_run
    from trainer.config import preset
    from trainer.fidelity import evaluate_policy
    from trainer.many import train_many
    from trainer.run import RunSpec

    out = Path(out)
    layouts = tuple(layouts or layout_names())
    demos = {(p, lay): DemoSet.from_demos([process_stroke(s) for s in persona_strokes(p, lay)])
             for p in PERSONAS for lay in layouts}
    rows: dict[str, dict] = {}
    for precision in ("fp32", "bf16"):
        config = preset("fast", {**(overrides or {}), "precision": precision,
                                 **({"epochs": epochs} if epochs else {})}, text=True)
        jobs = [RunSpec(f"{p}-{lay}-s{s}", d, s) for (p, lay), d in demos.items() for s in seeds]
        train_many(config, jobs, out / precision, processes=processes, resume=True)
        for job in jobs:
            policy, d = load_run(out / precision / job.name)
            summary = evaluate_policy(policy, d, seed=job.seed).summary
            rows[f"{precision}/{job.name}"] = {k: summary[k] for k in COLUMNS}
    table = {"epochs": config.epochs, "updates_per_run": config.epochs * config.updates_per_epoch,
             "seeds": list(seeds), "cells": []}
    for (p, lay) in demos:
        cell = {"persona": p, "layout": lay, "columns": {}}
        for col in COLUMNS:
            vals = {pr: [rows[f"{pr}/{p}-{lay}-s{s}"][col] for s in seeds]
                    for pr in ("fp32", "bf16")}
            cell["columns"][col] = {**vals, "fp32_sd": float(np.std(vals["fp32"], ddof=1)),
                                    "matches": bool(matches(vals["fp32"], vals["bf16"]))}
        cell["matches"] = all(c["matches"] for c in cell["columns"].values())
        table["cells"].append(cell)
    table["matches_everywhere"] = all(c["matches"] for c in table["cells"])
    (out / "table.json").write_text(json.dumps(table, indent=2) + "\n")
    return table


def markdown(table: dict) -> str:
    head = "| persona | layout | " + " | ".join(COLUMNS) + " | matches |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 3)]
    for cell in table["cells"]:
        parts = []
        for col in COLUMNS:
            c = cell["columns"][col]
            parts.append(f"{np.mean(c['fp32']):.3g}±{c['fp32_sd']:.2g} / "
                         f"{np.mean(c['bf16']):.3g}{'' if c['matches'] else ' ✗'}")
        lines.append(f"| {cell['persona']} | {cell['layout']} | " + " | ".join(parts)
                     + f" | {'yes' if cell['matches'] else 'no'} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a fast-preset field (as navstudy train --set)")
    args = ap.parse_args()
    table = precision_table(args.out, epochs=args.epochs,
                            seeds=tuple(int(s) for s in args.seeds.split(",")),
                            processes=args.processes,
                            overrides=dict(s.split("=", 1) for s in args.set))
    sys.stdout.write(
        f"{table['epochs']} epochs ({table['updates_per_run']} updates per run), seeds "
        f"{table['seeds']}; cells: fp32 mean±SD / bf16 mean (✗: differs by more than 2 SD)\n"
        f"{markdown(table)}\nbf16 matches everywhere: {table['matches_everywhere']}\n")


if __name__ == "__main__":
    main()
