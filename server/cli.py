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

    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bsub = bench.add_subparsers(dest="bench", required=True, metavar="WHAT")
    p = bsub.add_parser("env", help="env-steps/s of the batched numpy env and pybullet")
    p.add_argument("--json", action="store_true")
    p.add_argument("--sizes", type=_positive_int, nargs="+", default=[1, 64, 1024])
    p.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    p.set_defaults(func=_bench_env)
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
