"""`navstudy bench train --end-to-end`: where a whole training's wall time goes, in one run.

One training of a preset (default ``fast``, fewer epochs) on a persona's demonstrations, with
its files written as a queue worker writes them. The loop's phase clock
(:attr:`trainer.loop.Trainer.phases`) splits the wall time into start (pre-fill), interaction,
sample, update, evaluation and after-epoch (metrics, checkpoint), plus the final export; the
figures are:

- ``update_only_updates_per_s``: updates over the seconds spent in the update itself;
- ``end_to_end_updates_per_s``: updates over the whole wall time;
- ``shares``: each phase's fraction of the wall time, and ``outside_update_share``;
- ``projected_full_run``: the same per-epoch figures over the preset's own epoch count (the
  start and the export happen once, so a short run overstates them).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from trainer.config import preset


def bench_end_to_end(*, preset_name: str = "fast", epochs: int = 4, seed: int = 0,
                     layout: str = "room", persona: str = "front-curve",
                     threads: int = 1) -> dict:
    """Train once and report the phase shares (see the module docstring)."""
    from demos.demoset import DemoSet
    from demos.personas import persona_strokes
    from demos.processing import process_stroke
    from trainer.artifacts import finalize
    from trainer.loop import Trainer

    full = preset(preset_name, {"seed": seed, "threads": threads})
    config = preset(preset_name, {"seed": seed, "threads": threads, "epochs": epochs})
    demos = DemoSet.from_demos([process_stroke(s) for s in persona_strokes(persona, layout)])
    with tempfile.TemporaryDirectory(prefix="navstudy-bench-") as tmp:
        t0 = time.perf_counter()
        trainer = Trainer(config, demos, out_dir=Path(tmp))
        trainer.train(resume=False)
        t1 = time.perf_counter()
        finalize(trainer, tmp)
        t2 = time.perf_counter()
    phases = dict(trainer.phases)
    phases["export"] = t2 - t1
    # set-up (envs, buffers, networks) and anything the phase clock does not see
    phases["other"] = max(0.0, (t2 - t0) - sum(phases.values()))
    wall = t2 - t0
    updates = trainer.learner.updates
    once = ("start", "export", "other")
    per_epoch = {k: v / epochs for k, v in phases.items() if k not in once}
    full_wall = sum(phases[k] for k in once) + sum(per_epoch.values()) * full.epochs
    full_update = per_epoch["update"] * full.epochs
    return {
        "preset": preset_name, "epochs": epochs, "preset_epochs": full.epochs, "seed": seed,
        "layout": layout, "persona": persona, "threads": threads,
        "precision": trainer.config.precision, "precision_note": trainer.precision_note,
        "updates": updates, "wall_s": round(wall, 2),
        "update_only_updates_per_s": round(updates / phases["update"], 1),
        "end_to_end_updates_per_s": round(updates / wall, 1),
        "seconds": {k: round(v, 3) for k, v in phases.items()},
        "shares": {k: round(v / wall, 4) for k, v in phases.items()},
        "outside_update_share": round(1 - phases["update"] / wall, 4),
        "projected_full_run": {
            "wall_s": round(full_wall, 1),
            "end_to_end_updates_per_s": round(updates / epochs * full.epochs / full_wall, 1),
            "outside_update_share": round(1 - full_update / full_wall, 4)},
    }
