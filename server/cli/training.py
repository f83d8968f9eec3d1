"""Training commands: ``train``, ``train-many``, ``fidelity`` and ``bench train``."""

from __future__ import annotations

import json as jsonlib
import os
import time
from pathlib import Path
from typing import Annotated

import typer

from ._app import JSON_OPT, CLIError, app, bench_app, deprecated, emit, int_list, note, user_errors
from .demonstrations import collect_demos, load_demoset_file, load_stroke_file
from .progress import EpochProgress

PRESET_OPT = typer.Option(help="fast or paper")
EPOCHS_OPT = typer.Option(min=1, help="epochs (overrides the preset's)")
SET_OPT = typer.Option("--set", metavar="FIELD=VALUE",
                       help="override any training config field (repeatable)")
NO_RESUME_OPT = typer.Option("--no-resume", help="ignore existing checkpoints")


def parse_overrides(pairs: list[str]) -> dict:
    """``--set FIELD=VALUE`` pairs; a VALUE starting with ``[`` or ``{`` is JSON. The config
    validates the values (``trainer.config``)."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise CLIError(f"--set expects FIELD=VALUE, got {pair!r}")
        try:
            out[key.strip()] = jsonlib.loads(value) if value[:1] in "[{" else value
        except jsonlib.JSONDecodeError as err:
            raise CLIError(f"--set {key}: {value!r} is not valid JSON ({err.msg})") from None
    return out


def training_config(preset_name: str, pairs: list[str], epochs: int | None,
                    seed: int | None = None):
    """The config of ``--preset``, ``--set``, ``--epochs`` (and a seed), or a CLI error."""
    from trainer.config import preset

    overrides = parse_overrides(pairs)
    if epochs is not None:
        overrides["epochs"] = epochs
    if seed is not None:
        overrides["seed"] = seed
    return user_errors(preset, preset_name, overrides, text=True)


@app.command()
def train(
    demos: Annotated[str, typer.Option(help="directory of stroke JSON files or a demo set")],
    layout: Annotated[str, typer.Option()],
    out: Annotated[str, typer.Option(help="run directory (resumed if it has a checkpoint)")],
    seed: int | None = None,
    preset: Annotated[str, PRESET_OPT] = "fast",
    epochs: Annotated[int | None, EPOCHS_OPT] = None,
    set_: Annotated[list[str] | None, SET_OPT] = None,
    no_resume: Annotated[bool, NO_RESUME_OPT] = False,
) -> None:
    """Train a TD3+BC policy from demonstrations."""
    from trainer.artifacts import finalize
    from trainer.loop import Trainer

    config = training_config(preset, set_ or [], epochs, seed)
    ds = collect_demos(demos, layout)
    note(f"training {layout} on {ds.n_demos} demonstrations ({ds.transitions.size} "
         f"transitions), preset {preset}: {config.epochs} epochs x {config.steps_per_epoch} "
         f"steps, seed {config.seed}, {config.learner} learner ({config.precision})")
    t0 = time.perf_counter()
    with EpochProgress(f"{layout}") as progress:
        trainer = Trainer(config, ds, out_dir=out, callback=progress)
        if config.precision == "auto":  # resolved by the trainer: say what it picked, and why
            note(trainer.precision_note)
        # a checkpoint that cannot be resumed with these settings is the user's to fix
        result = user_errors(trainer.train, resume=not no_resume, prefix=f"{out}: ")
    paths = finalize(trainer, out)
    last = result.metrics[-1]
    print(f"{result.status} in {time.perf_counter() - t0:.0f} s: {last.updates} updates, last "
          f"eval success {last.success_rate:.0%}; policy: {paths['torchscript']}, "
          f"{paths['onnx']}")


def many_jobs(paths: list[str], layouts: list[str], seed: int) -> list:
    """One RunSpec per (demo set or stroke directory, layout), seeds seed, seed+1, ..."""
    from trainer.loop import RunSpec

    pairs = []
    for path in paths:
        p = Path(path)
        if p.is_file():
            found = [load_demoset_file(p).layout]
        elif p.is_dir():
            found = sorted({load_stroke_file(f).layout for f in sorted(p.glob("*.json"))})
            if not found:
                raise CLIError(f"no stroke files (*.json) in {path}")
        else:
            raise CLIError(f"{path}: no such file or directory")
        pairs += [(p, layout) for layout in found if not layouts or layout in layouts]
    if not pairs:
        raise CLIError("no demonstrations of the requested layouts")
    jobs, names = [], set()
    for i, (p, layout) in enumerate(pairs):
        name = f"{p.stem if p.is_file() else p.name}-{layout}"
        if name in names:
            raise CLIError(f"two inputs would both be named {name!r}; rename one")
        names.add(name)
        jobs.append(RunSpec(name, collect_demos(p, layout, participant=p.stem), seed + i))
    return jobs


@app.command("train-many")
def train_many(
    demos: Annotated[list[str], typer.Argument(
        metavar="DEMOS...", help="demo sets (.npz) or directories of stroke files; one policy "
                                 "per demo set and layout, named STEM-LAYOUT")],
    out: Annotated[str, typer.Option(help="output directory (one run directory each)")],
    layout: Annotated[list[str] | None, typer.Option(
        help="only this layout (repeatable; default: every layout found)")] = None,
    seed: Annotated[int, typer.Option(
        help="seed of the first policy; the i-th (in argument order) gets seed+i")] = 0,
    preset: Annotated[str, PRESET_OPT] = "fast",
    epochs: Annotated[int | None, EPOCHS_OPT] = None,
    set_: Annotated[list[str] | None, SET_OPT] = None,
    no_resume: Annotated[bool, NO_RESUME_OPT] = False,
    processes: Annotated[int, typer.Option(
        min=1, help="worker processes, one torch thread each (default: one per core)")]
    = os.cpu_count() or 1,
    group_size: Annotated[int | None, typer.Option(
        min=1, help="policies updated together in one process (default: spread evenly)")]
    = None,
) -> None:
    """Train many policies together (a whole study)."""
    from trainer.many import plan_groups
    from trainer.many import train_many as run_many

    config = training_config(preset, set_ or [], epochs)
    if config.learner != "fast":
        raise CLIError("train-many needs learner=fast (runs are updated together)")
    jobs = many_jobs(demos, layout or [], seed)
    groups = user_errors(plan_groups, jobs, processes, group_size)
    note(f"training {len(jobs)} policies in {len(groups)} group(s) of "
         f"{', '.join(str(len(g)) for g in groups)} on {min(processes, len(groups))} "
         f"process(es), preset {preset} ({config.precision}): {config.epochs} epochs x "
         f"{config.updates_per_epoch} updates each")
    t0 = time.perf_counter()

    def progress(p) -> None:  # one line per group epoch (the library reports, the CLI shows)
        m, eta = p.metrics, p.eta_s
        note(f"[group {p.group}/{p.groups}] epoch {m.epoch:>4}/{m.epochs} | {p.runs} "
             f"{p.layout} runs | success of {p.name} {m.success_rate:4.0%} | ETA "
             f"{int(eta // 60)}m{int(eta % 60):02d}s")

    results = user_errors(run_many, config, jobs, out, processes=processes,
                          group_size=group_size, resume=not no_resume, progress=progress,
                          prefix=f"{out}: ")
    wall = time.perf_counter() - t0
    done = sum(r.agent_updates for r in results)
    for r in results:
        for name, success in zip(r.names, r.success, strict=True):
            print(f"{name}: {r.status}, last eval success {success:.0%}")
    print(f"{len(jobs)} policies in {wall:.0f} s: {done} agent-updates, "
          f"{done / wall:.0f} agent-updates/s end to end (interaction, evaluation and export "
          f"included); run directories under {out}")


@app.command()
def fidelity(
    dir: Annotated[str, typer.Argument(help="training directory")],
    json: Annotated[bool, JSON_OPT] = False,
    plot: Annotated[str | None, typer.Option(metavar="OUT.png",
                                             help="draw policy paths over the demos")] = None,
    seed: int = 0,
    other_demos: Annotated[str | None, typer.Option(
        help="another participant's demos to compare Frechet with")] = None,
) -> None:
    """Generalisation tests and fidelity of a trained policy to its demonstrations."""
    from trainer.artifacts import load_run
    from trainer.fidelity import evaluate_policy

    policy, demos = user_errors(load_run, dir, errors=(FileNotFoundError,))
    other = collect_demos(other_demos, demos.layout) if other_demos else None
    ev = evaluate_policy(policy, demos, seed=seed, other_demos=other)
    if plot:
        from demos.plots import plot_evaluation

        plot_evaluation(ev, plot)
    s = ev.summary
    if json:
        emit(s)
        return
    print(f"{s['layout']}: success demo starts {s['success_demo_starts']:.0%}, random starts "
          f"{s['success_random_starts']:.0%}, random goals {s['success_random_goals']:.0%}, "
          f"moved human {s['success_moved_human']:.0%}")
    print(f"Frechet to demos {s['frechet_to_demos_m']:.3f} m; min human distance "
          f"{s['min_human_distance_m']:.2f} m (demos {s['demo_min_human_distance_m']:.2f} m); "
          f"speed-profile error {s['speed_profile_error_mps']:.3f} m/s")


@app.command(hidden=True)
def evaluate(
    dir: Annotated[str, typer.Argument()],
    json: Annotated[bool, JSON_OPT] = False,
    plot: Annotated[str | None, typer.Option()] = None,
    seed: int = 0,
    other_demos: Annotated[str | None, typer.Option()] = None,
) -> None:
    """The old name of ``fidelity`` ("evaluation" is the evaluation session's now)."""
    deprecated("navstudy evaluate", "navstudy fidelity")
    fidelity(dir, json=json, plot=plot, seed=seed, other_demos=other_demos)


def precision_list(text: str) -> list[str]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    bad = [v for v in values if v not in ("fp32", "bf16")]
    if not values or bad:
        raise CLIError(f"--precisions: the precisions are fp32 and bf16, got {text!r}")
    return values


@bench_app.command("queue")
def bench_queue(
    json: Annotated[bool, JSON_OPT] = False,
    jobs: Annotated[int, typer.Option(min=2, help="queued jobs in each pass")] = 8,
) -> None:
    """Queue throughput: the same jobs batched into one group vs one by one, in one run."""
    from server.bench_queue import bench_queue as bench

    r = bench(jobs=jobs)
    if json:
        emit(r)
        return
    b, s = r["batched"], r["sequential"]
    print(f"{r['jobs']} jobs: batched {b['agent_updates_per_s']} agent-updates/s "
          f"({b['wall_s']} s), one by one {s['agent_updates_per_s']} agent-updates/s "
          f"({s['wall_s']} s): x{r['speedup']}")


@bench_app.command("train")
def bench_train(
    json: Annotated[bool, JSON_OPT] = False,
    steps: Annotated[int, typer.Option(
        min=1, help="timed updates at E=1 and of SB3 (max(3, steps/E) for E policies)")] = 300,
    agents: Annotated[str, typer.Option(
        metavar="E,E,...", help="policies updated together, one row each")] = "1,8,48",
    precisions: Annotated[str, typer.Option(metavar="P,P", help="fp32 and/or bf16")]
    = "fp32,bf16",
    no_extras: Annotated[bool, typer.Option(
        "--no-extras", help="rows only: no thread sweep, side-by-side processes or profile")]
    = False,
    end_to_end: Annotated[bool, typer.Option(
        "--end-to-end", help="instead: one whole training (fast preset, --epochs), its "
                             "update-only and end-to-end rates and the share of each phase")]
    = False,
    epochs: Annotated[int, typer.Option(min=1, help="epochs of the --end-to-end run")] = 4,
) -> None:
    """Our TD3+BC update vs Stable-Baselines3 TD3's, in one run (or --end-to-end)."""
    if end_to_end:
        from trainer.bench_e2e import bench_end_to_end

        r = bench_end_to_end(epochs=epochs)
        if json:
            emit(r)
            return
        print(f"{r['preset']} preset, {r['epochs']} epochs, {r['updates']} updates in "
              f"{r['wall_s']} s: update only {r['update_only_updates_per_s']} updates/s, end "
              f"to end {r['end_to_end_updates_per_s']} updates/s; outside the update "
              f"{r['outside_update_share']:.0%}")
        print("phases: " + ", ".join(f"{k} {v:.1%}" for k, v in r["shares"].items()))
        pf = r["projected_full_run"]
        print(f"projected over {r['preset_epochs']} epochs: {pf['wall_s']} s, "
              f"{pf['end_to_end_updates_per_s']} updates/s, outside the update "
              f"{pf['outside_update_share']:.0%}")
        return
    from trainer.bench_train import bench_train as bench

    r = bench(steps=steps, agents=tuple(int_list(agents, "--agents")),
              precisions=tuple(precision_list(precisions)), extras=not no_extras)
    if json:
        emit(r)
        return
    print(f"{r['gflop_per_update']} GFLOP per agent-update, {r['threads']} threads; reference "
          f"(autograd) learner {r['reference_updates_per_s']} updates/s")
    for row in r["rows"]:
        print(f"E={row['agents']:>3} {row['precision']}: {row['ours_updates_per_s']:>7} "
              f"updates/s = {row['agent_updates_per_s']:>7} agent-updates/s; SB3 "
              f"{row['sb3_updates_per_s']} (x{row['ratio']}); {row['peak_fraction']:.0%} of "
              f"{row['peak_gflops']} GFLOP/s")
    for sb in r.get("side_by_side", []):
        print(f"{sb['processes']} processes x 1 thread, E={sb['agents_each']} {sb['precision']}"
              f" each: {sb['agent_updates_per_s']} agent-updates/s together")
    if "single_agent_fp32_by_threads" in r:
        print("E=1 fp32 by threads: " + ", ".join(
            f"{t}: {v}/s" for t, v in r["single_agent_fp32_by_threads"].items()))
    for name, shares in r.get("profile", {}).items():
        print(f"profile {name}: " + ", ".join(f"{k} {v:.0%}" for k, v in shares.items()))
    st = r["study"]
    print(f"study ({st['policies']} x {st['updates_each']} updates): "
          f"{r['study_estimate_hours']} h ({st['precision']}, {st['configuration']}); by "
          "precision: " + ", ".join(f"{p} {h} h" for p, h in st["hours_by_precision"].items()))
