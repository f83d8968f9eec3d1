"""The ``navstudy`` command line.

Each sub-command imports what it needs when it runs, so ``navstudy layouts`` does not pay for
torch or the web stack.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence


class CLIError(Exception):
    """An error to show the user as ``navstudy: error: ...`` with exit code 2."""


def _layouts(args: argparse.Namespace) -> int:
    from sim.layout import get_layout, layout_names

    names = args.name or layout_names()
    layouts = [get_layout(n).to_dict() for n in names]
    if args.json:
        print(json.dumps({"layouts": layouts}, indent=2))
        return 0
    for lay in layouts:
        x0, y0, x1, y1 = lay["bounds"]
        print(f"{lay['name']}: {x1 - x0:.2f} m x {y1 - y0:.2f} m, "
              f"{len(lay['obstacles'])} obstacles, {len(lay['scenarios'])} scenarios")
        for sc in lay["scenarios"]:
            h, r, g = sc["human"], sc["robot_start"], sc["goal"]
            print(f"  {sc['id']}: human ({h['x']:.2f}, {h['y']:.2f}, {h['yaw']:+.2f} rad)  "
                  f"robot ({r['x']:.2f}, {r['y']:.2f}, {r['yaw']:+.2f} rad)  "
                  f"goal ({g['x']:.2f}, {g['y']:.2f})  {sc['label']}")
    return 0


def _render_layouts(args: argparse.Namespace) -> int:
    from sim.layout import get_layout, layout_names
    from sim.plot import render_layouts

    path = render_layouts([get_layout(n) for n in layout_names()], args.out)
    print(path.resolve())
    return 0


def _bench_env(args: argparse.Namespace) -> int:
    from sim.bench import bench_env

    rows = bench_env(sizes=tuple(args.sizes), min_seconds=args.seconds)
    if args.json:
        print(json.dumps({"benchmark": "env", "rows": rows}, indent=2))
        return 0
    print(f"{'layout':<10}{'backend':<9}{'N':>6}{'env-steps/s':>14}")
    for r in rows:
        print(f"{r['layout']:<10}{r['backend']:<9}{r['num_envs']:>6}{r['steps_per_s']:>14,.0f}")
    return 0


def _process_demo(args: argparse.Namespace) -> int:
    from trainer.demos import DemoRejected, process_stroke
    from trainer.stroke import load_stroke

    stroke = _load_stroke(args.stroke, load_stroke)
    try:
        demo, reason = process_stroke(stroke), None
    except DemoRejected as rej:
        demo, reason = None, rej.reason
    if args.plot:
        from trainer.plots import plot_demo

        plot_demo(stroke, demo, args.plot, reason)
    s = demo.summary if demo else None
    result = {"accepted": demo is not None, "reason": reason,
              "n_executions": s.n_executions if s else 0,
              "n_transitions": s.n_transitions if s else 0,
              "max_deviation_m": s.max_deviation_m if s else None,
              "length_m": s.length_m if s else None,
              "duration_s": s.duration_s if s else None,
              "min_human_distance_m": s.min_human_distance_m if s else None}
    if args.json:
        print(json.dumps(result, indent=2))
    elif demo:
        print(f"accepted: {s.length_m:.2f} m in {s.duration_s:.1f} s, min human distance "
              f"{s.min_human_distance_m:.2f} m, {s.n_transitions} transitions from "
              f"{s.n_executions} executions (max deviation {s.max_deviation_m * 1000:.2f} mm)")
    else:
        print(f"rejected: {reason}")
    return 0 if demo else 2


def _load_stroke(path: str, loader: Callable) -> object:
    from trainer.stroke import StrokeFileError

    try:
        return loader(path)
    except StrokeFileError as err:
        raise CLIError(str(err)) from None


def _personas(args: argparse.Namespace) -> int:
    from pathlib import Path

    from trainer.personas import persona_strokes
    from trainer.stroke import save_stroke

    try:
        strokes = persona_strokes(args.name, args.layout, seed=args.seed)
    except ValueError as err:
        raise CLIError(str(err)) from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    counts: dict[int, int] = {}
    for st in strokes:
        i = counts[st.scenario] = counts.get(st.scenario, 0) + 1
        save_stroke(st, out / f"{args.name}_{st.layout}_s{st.scenario}_{i}.json")
    print(f"wrote {len(strokes)} strokes of {args.name} in {args.layout} to {out} "
          f"(per scenario: {', '.join(f'{k}: {v}' for k, v in sorted(counts.items()))})")
    return 0


def _demoset(args: argparse.Namespace) -> int:
    from pathlib import Path

    from trainer.demos import DemoRejected, process_stroke
    from trainer.demoset import DemoSet
    from trainer.stroke import load_stroke

    files = sorted(Path(args.strokes).glob("*.json"))
    if not files:
        raise CLIError(f"no stroke files (*.json) in {args.strokes}")
    demos, rejected = [], []
    for f in files:
        stroke = _load_stroke(str(f), load_stroke)
        if stroke.layout != args.layout:
            continue
        try:
            demos.append(process_stroke(stroke))
        except DemoRejected as rej:
            rejected.append((f.name, rej.reason))
    for name, reason in rejected:
        print(f"skipped {name}: {reason}")
    if not demos:
        raise CLIError(f"no accepted {args.layout} strokes in {args.strokes}")
    path = DemoSet.from_demos(demos, participant=args.participant).save(args.out)
    n = sum(d.transitions.size for d in demos)
    print(f"wrote {path}: {len(demos)} demonstrations, {n} transitions")
    return 0


def _bench_demos(args: argparse.Namespace) -> int:
    from trainer.bench import bench_demos

    result = bench_demos(repeats=args.repeats)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"process one stroke (16 executions): median {result['median_ms']:.1f} ms, "
              f"p90 {result['p90_ms']:.1f} ms over {result['runs']} runs")
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="navstudy", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("layouts", help="print the layouts: walls, bounds, scenarios")
    p.add_argument("name", nargs="*", help="layout names (default: all)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_layouts)

    p = sub.add_parser("render-layouts", help="draw every layout with its scenarios to a PNG")
    p.add_argument("--out", default="var/layouts.png", help="output PNG (default: %(default)s)")
    p.set_defaults(func=_render_layouts)

    p = sub.add_parser("process-demo", help="process a stroke JSON file into a demonstration")
    p.add_argument("stroke", help="stroke JSON file")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--plot", metavar="OUT.png", help="draw the stroke and the executed path")
    p.set_defaults(func=_process_demo)

    p = sub.add_parser("personas", help="write a synthetic participant's strokes as JSON files")
    p.add_argument("name", help="persona: front-curve or wall-follow")
    p.add_argument("--layout", required=True)
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_personas)

    p = sub.add_parser("demoset", help="process a directory of strokes into a demo set (.npz)")
    p.add_argument("strokes", help="directory of stroke JSON files")
    p.add_argument("--layout", required=True, help="use the strokes of this layout")
    p.add_argument("--out", required=True, help="output .npz file")
    p.add_argument("--participant", default="", help="pseudonymous code stored in the file")
    p.set_defaults(func=_demoset)

    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bsub = bench.add_subparsers(dest="bench", required=True, metavar="WHAT")
    p = bsub.add_parser("env", help="env-steps/s of the batched numpy env and pybullet")
    p.add_argument("--json", action="store_true")
    p.add_argument("--sizes", type=_positive_int, nargs="+", default=[1, 64, 1024])
    p.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    p.set_defaults(func=_bench_env)
    p = bsub.add_parser("demos", help="time processing one stroke (all 16 executions)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--repeats", type=_positive_int, default=3)
    p.set_defaults(func=_bench_demos)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    from sim.layout import LayoutError

    try:
        return func(args)
    except (CLIError, LayoutError) as err:
        parser.exit(2, f"navstudy: error: {err}\n")
    return 1


if __name__ == "__main__":
    sys.exit(main())
