"""The ``ofsmc`` command line: one function per subcommand, ``main(argv)`` for tests."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from ofsmc.errors import OfsmcError

__all__ = ["get_argument_parser", "main"]


def get_argument_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ofsmc",
        description="Output-feedback adaptive sliding-mode control for URDF robot arms.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("robots", help="list the robot names that --robot accepts")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("info", help="print a robot's joints, limits and parameterization")
    p.add_argument("robot", help="built-in or example-robot-data name, or a URDF path")
    p.add_argument("--params", default="full", help="full, masses, payload or base")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_info)
    return parser


def cmd_robots(args: argparse.Namespace) -> int:
    from ofsmc.robot.sources import BUILTIN_ROBOTS, EXAMPLE_ROBOTS

    print("built-in:          " + ", ".join(BUILTIN_ROBOTS))
    print("example-robot-data: " + ", ".join(EXAMPLE_ROBOTS))
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from ofsmc.robot import load_robot

    robot = load_robot(args.robot, params=args.params)
    info = {
        "name": robot.name,
        "urdf": str(robot.source.urdf),
        "nv": robot.nv,
        "joints": list(robot.joint_names),
        "locked": robot.locked,
        "position_lower": _finite_list(robot.position_lower),
        "position_upper": _finite_list(robot.position_upper),
        "velocity_limit": _finite_list(robot.velocity_limit),
        "effort_limit": _finite_list(robot.effort_limit),
        "params": robot.parameterization.kind,
        "theta_size": robot.parameterization.size,
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for key, value in info.items():
            print(f"{key:15s} {value}")
    return 0


def _finite_list(arr: np.ndarray) -> list[float | None]:
    return [float(x) if np.isfinite(x) else None for x in arr]


def main(argv: Sequence[str] | None = None) -> int:
    parser = get_argument_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except OfsmcError as err:
        print(f"ofsmc: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
