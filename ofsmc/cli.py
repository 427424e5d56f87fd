"""The ``ofsmc`` command line: one function per subcommand, ``main(argv)`` for tests."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Sequence

from ofsmc.errors import ConfigError, OfsmcError

__all__ = ["get_argument_parser", "main"]


def _add_model_options(p: argparse.ArgumentParser, *, bench: bool = False) -> None:
    """The load_robot options a user can set for run and bench."""
    p.add_argument("--lock", metavar="J1,J2=POS",
                   help="joints to lock, comma-separated: NAME (SRDF posture or 0) or NAME=POS "
                   "[rad or m]; 'none' locks nothing (default: the robot's, e.g. Panda's "
                   "fingers)")
    _add_theta_options(p)
    p.add_argument("--plant" if not bench else "--plants", metavar="ENGINE" if not bench
                   else "E1,E2", help="the engine integrating the plant: pinocchio (default) "
                   "or mujoco (pip install 'ofsmc[mujoco]'; effects with --set "
                   "plant.damping=urdf|VALUE, plant.armature=, plant.frictionloss=)" if not bench
                   else "plant engines, comma-separated: pinocchio, mujoco (a row per plant)")
    p.add_argument("--path", choices=("auto", "pinocchio", "compiled"),
                   help="simulation path: the fused compiled loop where supported (auto, the "
                   "default), Pinocchio's calls every step, or compiled (an error if "
                   "unsupported)")
    p.add_argument("--integrator", choices=("rk4", "rk2", "euler"),
                   help="the plant's integrator: rk4 (default; ~3e-11 rad error at 1 ms on "
                   "panda), rk2 (explicit midpoint) or euler (semi-implicit, MuJoCo's default; "
                   "~1e-3 rad at 1 ms)")


def _add_law_options(p: argparse.ArgumentParser) -> None:
    """The options that choose the controller, its reference and its settings (``run`` and
    ``franka``: one way of building them)."""
    from ofsmc.control.registry import ADAPTATION_LAWS, CONTROLLERS

    p.add_argument("--controller", help=f"one of {', '.join(CONTROLLERS)} (default aofbsmc)")
    p.add_argument("--velocity", help="velocity of smc/asmc/ct: true, difference, levant, linear")
    p.add_argument("--params", help="parameterization: full, masses, payload, base")
    p.add_argument("--duration", type=float, help="[s]")
    p.add_argument("--adaptation", choices=ADAPTATION_LAWS,
                   help="adaptation law of asmc/aofbsmc: gradient with the box projection (17), "
                   "log-det (every body stays physically consistent; params full, payload, "
                   "masses), or either with the prediction error of the filtered torque model "
                   "(composite, composite-log-det)")
    p.add_argument("--reference", choices=("square", "sine", "minjerk", "exciting",
                                           "excitation"),
                   help="reference kind (exciting: a sum of sines per joint, persistently "
                   "exciting; excitation: the Fourier series optimized for identification)")
    p.add_argument("--theta-hat", metavar="PARAMS.json",
                   help="start the controller's estimate from identified parameters "
                   "(ofsmc identify --out)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override any scenario field by dotted path, e.g. "
                   "controller.observer.epsilon=0.05 (repeatable)")


def _add_theta_options(p: argparse.ArgumentParser) -> None:
    """The options that choose what θ holds (run, bench, franka)."""
    p.add_argument("--friction", action="store_true",
                   help="add each joint's viscous and Coulomb friction to θ (a simulated plant "
                   "applies it)")
    p.add_argument("--armature", action="store_true", help="add each joint's armature to θ")
    p.add_argument("--repair-inertia", action="store_true",
                   help="move non-physical body inertias to the nearest physical ones (each "
                   "change is reported) instead of refusing the URDF")


def _add_output_options(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--out", help=f"result file (.npz; default {default})")
    p.add_argument("--plot", nargs="?", const="", default=None, metavar="PNG",
                   help="also write a PNG of tracking, error and torque (default: beside --out)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _lock_option(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    if text.strip().lower() == "none":
        return ()
    return tuple(x.strip() for x in text.split(",") if x.strip())


def get_argument_parser() -> argparse.ArgumentParser:
    from ofsmc.control.registry import ADAPTATION_LAWS

    parser = argparse.ArgumentParser(
        prog="ofsmc",
        description="Output-feedback adaptive sliding-mode control for URDF robot arms.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("robots", help="list the robot names that --robot accepts")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("controllers", help="list the controllers --controller accepts")
    p.set_defaults(func=cmd_controllers)

    p = sub.add_parser("info", help="print a robot's joints, limits and parameterization")
    p.add_argument("robot", help="built-in or example-robot-data name, or a URDF path")
    p.add_argument("--params", default="full", help="full, masses, payload or base")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("run", help="run one closed-loop simulation and print its metrics")
    p.add_argument("--scenario", help="a named scenario (see --list); other options override it")
    p.add_argument("--list", action="store_true", help="list the named scenarios and exit")
    p.add_argument("--robot", help="robot name or URDF path (default two_link_planar)")
    _add_law_options(p)
    p.add_argument("--dt", type=float, help="control period [s]")
    p.add_argument("--substeps", type=int, help="integrator steps per control period")
    p.add_argument("--noise", help="'paper' (σ_q = 1e-3 rad, σ_τ = 0.5 N·m), 'none', or "
                   "SIGMA_Q,SIGMA_TAU")
    p.add_argument("--counts-per-rev", type=int, help="encoder quantization")
    p.add_argument("--delay", type=int, help="measurement delay [samples]")
    p.add_argument("--seed", type=int, help="noise seed")
    _add_output_options(p, "out/<scenario>.npz")
    _add_model_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("franka", help="run a controller as the 1 kHz torque loop of a Franka "
                       "arm (libfranka; pip install 'ofsmc[franka]'), or dry-run it")
    p.add_argument("--host", help="the robot's IP address (or franky-sim's, e.g. 127.0.0.1): "
                   "its URDF, load and pose are read from it")
    p.add_argument("--urdf", metavar="FILE", help="the robot's URDF instead of the one it "
                   "serves (with --dry-run and no --host: the model to simulate)")
    p.add_argument("--dry-run", action="store_true",
                   help="run the same loop against ofsmc's own simulator of the robot's model "
                   "(the robot, if --host is given, is read but never moved); --set plant.* "
                   "adds joint effects")
    p.add_argument("--realtime", choices=("auto", "enforce", "ignore"), default="auto",
                   help="libfranka's real-time requirement: enforce (a real-time kernel), "
                   "ignore, or auto (default: ignore on a loopback address, i.e. a simulator, "
                   "and for a dry run, which only reads the robot; else enforce)")
    p.add_argument("--rotor-inertia", action="store_true",
                   help="add each joint's reflected rotor inertia (the URDF's motor_inertia × "
                   "gear_ratio²) to the model as armature (franky-sim simulates rotors; the "
                   "real robot's joint torque control hides most of theirs)")
    p.add_argument("--cutoff", metavar="HZ", default="100",
                   help="libfranka's low-pass on the torque command [Hz], or 'none' "
                   "(default 100, libfranka's)")
    p.add_argument("--no-rate-limit", action="store_true",
                   help="send the torque without libfranka's 1000 N·m/s rate limit")
    p.add_argument("--start-velocity", type=float, metavar="RAD_S",
                   help="peak joint velocity of the move to the start pose [rad/s] "
                   "(default 0.3)")
    p.add_argument("--reference-velocity", type=float, metavar="FRACTION",
                   help="the largest fraction of a joint's velocity limit the reference may "
                   "ask for (default 0.5)")
    p.add_argument("--max-error", type=float, metavar="RAD",
                   help="stop the robot when a joint is this far from its reference [rad] "
                   "(default 0.3)")
    _add_law_options(p)
    _add_theta_options(p)
    _add_output_options(p, "out/franka-<controller>[-dry-run].npz")
    p.set_defaults(func=cmd_franka, scenario=None, robot=None, dt=None, substeps=None,
                   noise=None, counts_per_rev=None, delay=None, seed=None, lock=None,
                   plant=None, path=None, integrator=None)

    p = sub.add_parser("table", help="the benchmark's table of result files (any run: ofsmc "
                       "run, franka, bench)")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.add_argument("--json", action="store_true", help="one JSON object per file, a list")
    p.set_defaults(func=cmd_table)

    p = sub.add_parser("paper", help="reproduce the paper: Figs 1–11, claims.json, claims.md")
    p.add_argument("--out", default="out/paper", help="output folder (default out/paper)")
    p.add_argument("--duration", type=float, help="shorten every run [s] (default: 20 s)")
    p.add_argument("--no-results", action="store_true", help="do not save the result files")
    p.add_argument("--workers", type=int, default=None,
                   help="processes running the scenarios side by side (default: 2, or 1 on a "
                   "single core)")
    p.set_defaults(func=cmd_paper)

    p = sub.add_parser("replay", help="replay result files in meshcat (live, or --html)")
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="result files (.npz); several are drawn side by side")
    p.add_argument("--html", metavar="OUT", help="write a self-contained HTML instead of serving")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (default 1)")
    p.add_argument("--fps", type=float, default=30.0, help="display frame rate (default 30)")
    p.add_argument("--no-ghost", action="store_true", help="do not draw the desired-path ghost")
    p.add_argument("--loops", type=int, default=0,
                   help="live: play this many times, then exit (default: until Ctrl-C)")
    p.set_defaults(func=cmd_replay)

    from ofsmc.bench.sweep import DEFAULT_CONTROLLERS, DEFAULT_ROBOTS

    p = sub.add_parser("identify", help="identify inertial parameters from logged runs")
    p.add_argument("files", nargs="+", metavar="FILE", help="ofsmc result files (.npz) or CSV "
                   "files of t, q_<joint>…, tau_<joint>…")
    p.add_argument("--robot", help="the robot (default: the one in the first result file)")
    p.add_argument("--params", default="base", choices=("base", "full"))
    p.add_argument("--consistent", action="store_true",
                   help="full parameters with every body physically consistent (J ≻ 0)")
    p.add_argument("--cutoff", type=float, default=10.0,
                   help="zero-phase low-pass cutoff [Hz] (default 10)")
    p.add_argument("--sampled-torque", action="store_true",
                   help="the torques were measured at the samples (default: held over each "
                   "sample, as a controller commands them)")
    p.add_argument("--friction", action="store_true", help="identify joint friction too")
    p.add_argument("--armature", action="store_true", help="identify rotor armature too "
                   "(it regroups with the body's inertia about the axis where only the sum "
                   "is seen)")
    p.add_argument("--method", default="ls", choices=("ls", "iv"),
                   help="ls: weighted least squares; iv: IDIM-IV, instruments from the run's "
                   "closed loop simulated with the estimate, with the Hausman test of LS "
                   "(result files only)")
    p.add_argument("--holdout", type=float, default=0.2, metavar="SHARE",
                   help="share of each log (its end) kept out of the fit for validation "
                   "(default 0.2; 0: none)")
    p.add_argument("--validate", nargs="+", default=(), metavar="FILE",
                   help="validate on these files instead of a held-out share")
    p.add_argument("--prior", default=None, metavar="urdf|box|FILE",
                   help="--consistent: the prior the log-det divergence pulls towards (the "
                   "URDF's values, the default; a box guess; or a parameters file)")
    p.add_argument("--weight", type=float, default=None,
                   help="--consistent: the divergence's weight (default: chosen on the "
                   "held-out data)")
    p.add_argument("--min-speed", type=float, default=None, metavar="RAD_S",
                   help="leave out rows of a joint slower than this (default 0.05 with "
                   "--friction, else 0)")
    p.add_argument("--lock", metavar="J1,J2=POS", help="joints locked in the runs")
    p.add_argument("--out", help="write the parameters (JSON) here")
    p.add_argument("--urdf", help="write a copy of the URDF with the identified inertias "
                   "(needs --consistent)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("bench", help="the cross-robot benchmark (local processes or Dask)")
    p.add_argument("--robots", default=None,
                   help="comma-separated robot names or URDF paths (default: "
                   f"{','.join(DEFAULT_ROBOTS)}; with --robustness five arms)")
    p.add_argument("--controllers", default=None,
                   help="comma-separated NAME or NAME:VELOCITY (e.g. asmc:difference); default "
                   f"{','.join(DEFAULT_CONTROLLERS)}; with --robustness the paper's six")
    p.add_argument("--robustness", action="store_true",
                   help="the robustness benchmark: each axis (--axes) swept alone over its "
                   "severity levels, scored per robot × controller × axis (score: fraction "
                   "succeeded; critical: the first level most seeds fail)")
    p.add_argument("--axes", default=None, help="robustness axes, comma-separated: model, "
                   "noise, torque_noise, torque_response, delay, perturbation; friction_loss, "
                   "damping (MuJoCo plant). Default: the six, and the two with --plants …mujoco")
    p.add_argument("--tolerance", type=float, default=None,
                   help="robustness: success = no divergence and the worst joint's RMS error "
                   "after 1 s ≤ this [rad] (default 0.05)")
    p.add_argument("--charts", default=None, metavar="DIR",
                   help="robustness: write the per-robot bar charts and per-axis heatmaps "
                   "(PNG) and the scores (scores.json, scores.csv) into DIR")
    p.add_argument("--velocity", default=None,
                   help="velocity source for the state-feedback controllers listed without "
                   "':VELOCITY' (true, difference, levant, linear)")
    p.add_argument("--seeds", type=int, default=None,
                   help="run seeds 0…N−1 (default 1; with --robustness 3)")
    p.add_argument("--noise", default=None, help="noise levels, multiples of the paper's "
                   "(comma-separated; 1 = σ_q 1e-3 rad, σ_τ 0.5 N·m per 300 N·m of limit; "
                   "default 0,1)")
    p.add_argument("--mismatch", default=None, help="θ̂(0)/θ factors (comma-separated; "
                   "default 0.5: every model starts at half the true parameters)")
    p.add_argument("--payload", default=None, help="payloads on the last link [kg] (default 0)")
    p.add_argument("--adaptation", default=None, metavar="LAWS",
                   help="adaptation laws of the adaptive rows, comma-separated (one row per "
                   f"law): {', '.join(ADAPTATION_LAWS)}; default each controller's own")
    p.add_argument("--duration", type=float, default=None,
                   help="[s] per run (default 8; with --robustness 10)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--executor", default="local", choices=("local", "dask"))
    p.add_argument("--scheduler", help="address of an existing Dask scheduler")
    p.add_argument("--cache", default=".ofsmc-cache/bench",
                   help="row cache folder (default .ofsmc-cache/bench); 'none' disables")
    p.add_argument("--csv", help="also write the table as CSV")
    p.add_argument("--json", action="store_true", help="print a JSON list of rows on stdout")
    _add_model_options(p, bench=True)
    p.set_defaults(func=cmd_bench)
    return parser


def cmd_robots(args: argparse.Namespace) -> int:
    from ofsmc.robot.sources import BUILTIN_ROBOTS, EXAMPLE_ROBOTS

    print("built-in:          " + ", ".join(BUILTIN_ROBOTS))
    print("example-robot-data: " + ", ".join(EXAMPLE_ROBOTS))
    return 0


def cmd_controllers(args: argparse.Namespace) -> int:
    from ofsmc.control import REGISTRY

    for e in REGISTRY.values():
        vel = ("--velocity " + "|".join(e.velocity_sources)) if e.velocity_sources else \
            "own velocity estimate"
        print(f"{e.name:9s} {e.equations:16s} {e.description}; {vel}; paths: "
              f"{', '.join(e.paths)}")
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
        "theta_size": int(robot.theta.size),
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for key, value in info.items():
            print(f"{key:15s} {value}")
    return 0


def _scenario_from_args(args: argparse.Namespace):
    """The scenario the ``run`` options describe (a named one, or the robot's default)."""
    from dataclasses import replace

    from ofsmc.control.factory import STATE_FEEDBACK
    from ofsmc.scenarios import PAPER_NOISE, default_scenario, get_scenario, override

    name = args.controller or (get_scenario(args.scenario).controller.name if args.scenario
                               else "aofbsmc")
    if args.velocity and name not in STATE_FEEDBACK:
        raise ConfigError(f"--velocity {args.velocity}: {name} estimates its own velocity; "
                          f"--velocity applies to {', '.join(STATE_FEEDBACK)}")
    if args.scenario:
        scn = get_scenario(args.scenario)
        if args.robot or args.controller or args.velocity or args.params:
            spec = scn.controller
            if args.controller:
                spec = replace(spec, name=args.controller)
            if args.velocity:
                spec = replace(spec, velocity=args.velocity)
            scn = replace(scn, controller=spec, robot=args.robot or scn.robot,
                          params=args.params or scn.params)
    else:
        scn = default_scenario(args.robot or "two_link_planar", args.controller or "aofbsmc",
                               velocity=args.velocity or "true", params=args.params)
    # every option is a dotted setting applied through override(), so it is recorded in
    # scn.fixed: the per-robot defaults never replace it, and build() refuses one that
    # cannot apply (a setting is never dropped)
    settings: list[tuple[str, object, str]] = []  # (path, value, how the user said it)
    if args.adaptation:
        entry = scn.controller.entry
        if not entry.adaptive or entry.family == "smo":
            why = ("adapts by its own law (28), not (16)" if entry.adaptive else
                   "does not adapt")
            raise ConfigError(f"--adaptation {args.adaptation}: {scn.controller.name} {why}; "
                              "use asmc or aofbsmc")
        settings.append(("controller.adaptation.law", args.adaptation, "--adaptation"))
    if args.reference:
        settings.append(("reference.kind", args.reference, "--reference"))
    for name in ("duration", "dt", "substeps", "seed", "path", "integrator"):
        if getattr(args, name) is not None:
            settings.append((f"sim.{name}", getattr(args, name), f"--{name}"))
    if args.noise is not None:
        text = args.noise.strip().lower()
        if text == "paper":
            sq, st = PAPER_NOISE.sigma_q, PAPER_NOISE.sigma_tau
        elif text == "none":
            sq, st = 0.0, 0.0
        else:
            try:
                sq, st = (float(x) for x in text.split(","))
            except ValueError:
                raise ConfigError(
                    f"--noise {args.noise!r}: expected 'paper', 'none' or SIGMA_Q,SIGMA_TAU "
                    "(e.g. 1e-3,0.5)"
                ) from None
        settings += [("sim.noise.sigma_q", sq, "--noise"), ("sim.noise.sigma_tau", st, "--noise")]
    if args.counts_per_rev is not None:
        settings.append(("sim.noise.counts_per_rev", args.counts_per_rev, "--counts-per-rev"))
    if args.delay is not None:
        settings.append(("sim.noise.delay", args.delay, "--delay"))
    if args.plant is not None:
        settings.append(("plant.engine", args.plant.strip().lower(), "--plant"))
    model = {"lock": _lock_option(args.lock), "friction": args.friction or None,
             "armature": args.armature or None, "repair_inertia": args.repair_inertia or None}
    settings += [(k, v, "--" + k.replace("_", "-")) for k, v in model.items() if v is not None]
    said: dict[str, str] = {}  # each setting's path → how the user gave it (once only)
    for path, value, flag in settings:
        said[path] = flag
        try:
            scn = override(scn, path, value)
        except ConfigError as err:
            raise ConfigError(f"{flag}: {err}") from None
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--set {item!r}: expected FIELD=VALUE")
        if key.strip() in said:  # two values for one setting: neither may be dropped
            raise ConfigError(f"--set {item.strip()}: {key.strip()} is already given by "
                              f"{said[key.strip()]}; give each setting once")
        said[key.strip()] = f"--set {item.strip()}"
        try:
            scn = override(scn, key.strip(), value.strip())
        except ConfigError as err:
            raise ConfigError(f"--set {item.strip()}: {err}") from None
    if args.theta_hat:  # last: on the model every other option describes
        scn = _theta_hat_from_file(scn, args.theta_hat)
    return scn


def _theta_hat_from_file(scn, path: str):
    """``scn`` starting its controller from the parameters file ``path`` (``--theta-hat``):
    the file's inertial parameters in the scenario's parameterization, and its identified
    joint terms (friction, armature) where the scenario adapts them too."""
    from dataclasses import replace

    from ofsmc.ident import parameters_theta, read_parameters
    from ofsmc.scenarios import override
    from ofsmc.scenarios.base import scenario_robot

    model = scenario_robot(scn)
    theta = parameters_theta(read_parameters(path), model)
    if scn.theta_hat_factor is not None and "theta_hat_factor" not in scn.fixed:
        scn = replace(scn, theta_hat_factor=None)  # a named scenario's own start gives way
    if scn.theta_hat_guess is not None and "theta_hat_guess" not in scn.fixed:
        scn = replace(scn, theta_hat_guess=None)
    try:
        return override(scn, "controller.theta_hat", tuple(theta))
    except ConfigError as err:
        raise ConfigError(f"--theta-hat {path}: {err}") from None


PROGRESS_MODES = ("bar", "lines", "none")


def progress_mode() -> str:
    """How progress is shown: ``OFSMC_PROGRESS`` = ``bar`` (tqdm), ``lines`` (a plain line on
    stderr at the start and every second: logs, CI, a parent process waiting for the work to
    begin) or ``none``; by default a bar on a terminal, else nothing.

    Raises:
        ConfigError: ``OFSMC_PROGRESS`` holds something else.
    """
    import os

    mode = os.environ.get("OFSMC_PROGRESS", "").strip().lower()
    if not mode:
        return "bar" if sys.stderr.isatty() else "none"
    if mode not in PROGRESS_MODES:
        raise ConfigError(f"OFSMC_PROGRESS={mode!r}: expected one of {', '.join(PROGRESS_MODES)}")
    return mode


class ProgressBar:
    """Progress on stderr (:func:`progress_mode`), called as ``bar(done, total)``. ``unit``
    names what is counted; ``scale`` turns counts into it."""

    def __init__(self, label: str, *, unit: str = "s", scale: float = 1.0) -> None:
        self.label, self.unit, self.scale = label, unit, scale
        self.mode = progress_mode()
        self.enabled = self.mode != "none"
        self._bar = None
        self._last, self._done = -math.inf, -1
        self._start: float | None = None
        self._first = 0

    def __call__(self, done: int, total: int, *_: object) -> None:
        _TICKER.stop()  # the work has begun: compiling is over
        if not self.enabled or total == 0:
            return
        if self.mode == "lines":
            import time

            now = time.monotonic()
            if self._start is None:
                self._start, self._first = now, done
            if (now - self._last >= 1.0 or done >= total) and done != self._done:
                self._last, self._done = now, done
                eta = ""
                if self._first < done < total:  # the rate so far, of what ran here
                    rate = (done - self._first) / max(now - self._start, 1e-9)
                    eta = f", ETA {(total - done) / rate:.0f} s"
                print(f"ofsmc: {self.label} {done * self.scale:.6g}/{total * self.scale:.6g} "
                      f"{self.unit}{eta}", file=sys.stderr, flush=True)
            return
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(total=round(total * self.scale, 3), desc=self.label,
                             unit=self.unit, file=sys.stderr, leave=True)
        self._bar.n = round(done * self.scale, 3)
        self._bar.refresh()
        if done >= total:
            self._bar.close()


def cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ofsmc.scenarios import list_scenarios, run_scenario

    if args.list:
        for name, text in list_scenarios().items():
            print(f"{name:18s} {text}")
        return 0
    scn = _scenario_from_args(args)
    out, plot_target = _output_targets(args, Path("out") / f"{Path(scn.name).name}.npz")
    progress = None if args.json else ProgressBar(
        scn.name, unit="s", scale=scn.sim.duration / max(1, scn.sim.samples))
    result = run_scenario(scn, progress=progress)
    path, metrics, plot_path = _save_outputs(result, out, plot_target)
    if args.json:
        payload = dict(metrics)
        entry = scn.controller.entry
        payload.update({"scenario": scn.name, "robot": scn.robot,
                        "controller": result.meta.get("controller"),
                        "adaptation": (scn.controller.adaptation.law if entry.adaptive
                                       and entry.family != "smo" else None),
                        "out": str(path),
                        "plot": None if plot_path is None else str(plot_path),
                        "message": result.message,
                        "real_time_factor": result.meta.get("real_time_factor"),
                        "path": result.meta.get("path"),
                        "plant": result.meta.get("plant"),
                        "design_warnings": result.meta.get("design", {}).get("warnings", [])})
        from ofsmc._json import json_safe

        print(json.dumps(json_safe(payload)))
    else:
        _print_metrics(scn, result, metrics)
        print(f"result: {path}" + (f"   plot: {plot_path}" if plot_path else ""))
    return _exit_code(result, f"the partial run is saved in {path} (status interrupted)")


def _output_targets(args: argparse.Namespace, default):
    """``(result file, plot file or None)`` of ``--out`` / ``--plot``, both checked writable
    before any work starts."""
    from pathlib import Path

    from ofsmc._files import check_writable

    out = Path(args.out) if args.out else default
    if out.suffix != ".npz" and not out.is_dir():
        out = out.with_name(out.name + ".npz")
    check_writable(out, what="--out")
    plot_target = None
    if args.plot is not None:
        plot_target = Path(args.plot) if args.plot else out.with_suffix(".png")
        check_writable(plot_target, what="--plot")
    return out, plot_target


def _save_outputs(result, out, plot_target):
    """Save the result (and its plot), shielded from a second interrupt: ``(path, metrics,
    plot path or None)``."""
    from ofsmc._signals import deferred_interrupts

    with deferred_interrupts("saving the result"):
        path = result.save(out)
        metrics = result.metrics()
        plot_path = None
        if plot_target is not None and result.signals["t"].size > 1:
            from ofsmc.viz import plot_run

            plot_path = plot_run(result, plot_target)
    return path, metrics, plot_path


def _exit_code(result, saved: str) -> int:
    """0 for a run that ended ``ok``, 128 + the signal for an interrupted one, else 1."""
    if result.status == "interrupted":
        from ofsmc._signals import exit_code

        print(f"ofsmc: interrupted at t = {result.t_end:.3f} s; {saved}", file=sys.stderr)
        return exit_code()
    return 0 if result.status == "ok" else 1


def _franka_config(args: argparse.Namespace):
    """The :class:`~ofsmc.franka.FrankaConfig` the ``franka`` options describe."""
    from ofsmc.franka import FrankaConfig

    text = str(args.cutoff).strip().lower()
    try:
        cutoff = None if text == "none" else float(text)
    except ValueError:
        raise ConfigError(f"--cutoff {args.cutoff!r}: expected a frequency [Hz] below 1000 or "
                          "'none'") from None
    given = {"cutoff_frequency": cutoff, "rate_limit": not args.no_rate_limit}
    if args.reference_velocity is not None:
        given["reference_velocity_fraction"] = args.reference_velocity
    for name in ("start_velocity", "max_error"):
        if getattr(args, name) is not None:
            given[name] = getattr(args, name)
    try:
        return FrankaConfig(**given)
    except ConfigError as err:
        flag = {"cutoff_frequency": "--cutoff", "start_velocity": "--start-velocity",
                "max_error": "--max-error", "reference_velocity_fraction":
                "--reference-velocity"}
        name = str(err).split("=")[0]
        raise ConfigError(f"{flag.get(name, name)}: {err}") from None


def cmd_franka(args: argparse.Namespace) -> int:
    """``ofsmc franka``: a controller as the robot's torque loop (or its dry run)."""
    from pathlib import Path

    from ofsmc.franka import connect, run_franka, with_robot_reference

    config = _franka_config(args)
    out, plot_target = _output_targets(args, Path("out") / (
        f"franka-{args.controller or 'aofbsmc'}{'-dry-run' if args.dry_run else ''}.npz"))
    robot, model = connect(args.host, urdf=args.urdf, dry_run=args.dry_run,
                           realtime=args.realtime, rotor=args.rotor_inertia)
    try:
        args.robot = str(model.urdf)
        scn = with_robot_reference(_scenario_from_args(args), robot.read().q)
        progress = (lambda *_: _TICKER.stop()) if args.json else ProgressBar(
            f"franka {'dry run' if args.dry_run else args.host}", unit="s",
            scale=scn.sim.duration / max(1, scn.sim.samples))
        result = run_franka(scn, robot, model, config, progress=progress)
    finally:
        robot.close()
    path, metrics, plot_path = _save_outputs(result, out, plot_target)
    timing = result.meta["franka"]["timing"]
    if args.json:
        from ofsmc._json import json_safe

        payload = dict(metrics)
        payload.update({"status": result.status, "message": result.message,
                        "samples": int(result.signals["t"].size), "t_end": result.t_end,
                        "robot": result.meta.get("robot"), "host": args.host,
                        "dry_run": bool(args.dry_run), "controller": result.meta.get("controller"),
                        "scenario": scn.name, "out": str(path),
                        "plot": None if plot_path is None else str(plot_path),
                        "timing": timing, "model": result.meta["franka"]["model"],
                        "gains": result.meta.get("gains"),
                        "plant": result.meta.get("plant")})
        print(json.dumps(json_safe(payload)))
    else:
        where = "dry run (ofsmc's simulator)" if args.dry_run else f"robot at {args.host}"
        _print_headline(scn, result, f"{where} · {result.signals['t'].size} samples of "
                        f"{scn.sim.samples}")
        _print_joint_metrics(result, metrics)

        def us(key: str) -> str:
            value = timing.get(key)
            return "—" if value is None else f"{value:.0f}"

        rate = timing["success_rate_min"]
        print(f"  cycle: state → command p50 {us('compute_p50_us')} µs, p99 "
              f"{us('compute_p99_us')} µs, max {us('compute_max_us')} µs of "
              f"{timing['budget_us']:.0f} µs; {timing['missed_cycles']} missed cycles; command "
              f"success rate ≥ {'—' if rate is None else f'{rate:.3g}'}")
        print(f"result: {path}" + (f"   plot: {plot_path}" if plot_path else ""))
    return _exit_code(result, f"the robot was stopped and the log is saved in {path}")


def cmd_table(args: argparse.Namespace) -> int:
    """``ofsmc table FILE...``: each result file as a row of the benchmark's table."""
    from ofsmc._json import json_safe
    from ofsmc.bench import format_table, result_row
    from ofsmc.sim import load_result

    rows = [dict(result_row(load_result(f)), file=str(f)) for f in args.files]
    if args.json:
        print(json.dumps(json_safe(rows)))
    else:
        print(format_table(rows))
    return 0


def cmd_paper(args: argparse.Namespace) -> int:
    import time

    from ofsmc.scenarios.claims import CLAIM_RUNS
    from ofsmc.viz.paper_figures import write_paper

    t0 = time.perf_counter()
    done = []

    def report(name: str, res, seconds: float) -> None:
        done.append(name)
        print(f"[{len(done):2d}/{len(CLAIM_RUNS)}] {name:18s} {res.status:9s} "
              f"t_end {res.t_end:6.2f} s  ({seconds:4.1f} s)", flush=True)

    from pathlib import Path

    from ofsmc._files import check_writable

    check_writable(Path(args.out) / "claims.json", what="--out")
    import os

    workers = args.workers if args.workers is not None else min(2, os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError(f"--workers {workers}: expected a whole number ≥ 1")
    statuses: dict[str, tuple[str, float]] = {}
    members = [0]  # ensemble members that escaped besides the runs themselves

    def report_and_note(name: str, res, seconds: float) -> None:
        statuses[name] = (res.status, res.t_end)
        ens = res.meta.get("ensemble") or {}
        members[0] += sum(s == "diverged" for s in ens.get("status", [])[1:])
        report(name, res, seconds)

    # the claims measure escapes (the SMO's printed readings, the paper's ε = 0.05): their
    # divergences are expected, said once below instead of a warning each
    quiet = _DropDivergences()
    logging.getLogger("ofsmc.sim.loop").addFilter(quiet)  # where the records are made
    try:
        out = write_paper(args.out, duration=args.duration, save_results=not args.no_results,
                          report=report_and_note, workers=workers)
    except KeyboardInterrupt:
        from ofsmc._signals import exit_code

        if len(done) == len(CLAIM_RUNS):
            kept = "" if args.no_results else f"; all {len(done)} runs are saved in " \
                f"{args.out}/runs/ (ofsmc replay draws any of them)"
            print(f"ofsmc: paper interrupted while drawing the figures: claims not written"
                  f"{kept}", file=sys.stderr)
        else:
            kept = "" if args.no_results else f"; the runs so far are in {args.out}/runs/"
            print(f"ofsmc: paper interrupted after {len(done)} of {len(CLAIM_RUNS)} runs: no "
                  f"figures or claims written (they need every run whole){kept}",
                  file=sys.stderr)
        return exit_code()
    finally:
        logging.getLogger("ofsmc.sim.loop").removeFilter(quiet)
    escaped = [f"{n} ({t:.3f} s)" for n, (st, t) in statuses.items() if st == "diverged"]
    if escaped:
        print(f"\n{len(escaped)} runs escaped, as the claims that measure them expect "
              f"(and {members[0]} members of their ensembles): {', '.join(escaped)}")
    print(f"\nclaims ({args.out}/claims.json, claims.md):")
    for c in out["claims"]:
        verdict = "holds" if c.holds else "MARGINAL" if c.marginal else "DOES NOT HOLD"
        print(f"  {c.id:3s} {verdict:14s} {c.claim}")
        print(f"      {c.measured}")
    print(f"\n{len(out['figures'])} figures in {args.out}/  ({time.perf_counter() - t0:.0f} s)")
    if not args.no_results:
        runs = Path(args.out) / "runs"
        size = sum(p.stat().st_size for p in runs.glob("*.npz"))
        print(f"the runs: {runs}/ ({len(out['runs'])} result files, {size / 1e6:.0f} MB; "
              "--no-results does not keep them)")
    return 0


class _DropDivergences(logging.Filter):
    """Drops the log records of divergences (:data:`ofsmc.sim.loop.DIVERGED`); the forked
    workers of ``ofsmc paper`` inherit it."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not getattr(record, "divergence", False)


def cmd_replay(args: argparse.Namespace) -> int:
    from ofsmc.sim import load_result
    from ofsmc.viz.replay import replay_live, write_html

    results = [load_result(f) for f in args.files]
    if args.html:
        path = write_html(results, args.html, fps=args.fps, speed=args.speed,
                          ghost=not args.no_ghost)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB); open it in a browser")
        return 0

    def show(url: str) -> None:
        print(f"meshcat viewer: {url}", flush=True)

    try:
        replay_live(results, fps=args.fps, speed=args.speed, ghost=not args.no_ghost,
                    loops=args.loops if args.loops > 0 else 10**9, on_url=show)
    except KeyboardInterrupt:
        from ofsmc._signals import handled_interrupt

        handled_interrupt()  # Ctrl-C is how a live replay ends
        print("stopped")
    return 0


def _names(name: str, text: str) -> list[str]:
    """A comma-separated list of ``--name``: at least one item, none twice (a row each)."""
    items = [x.strip() for x in text.split(",")]
    if not items or not all(items):
        raise ConfigError(f"--{name} {text!r}: expected comma-separated names, none empty")
    twice = sorted({x for x in items if items.count(x) > 1})
    if twice:
        raise ConfigError(f"--{name} {text!r}: {', '.join(twice)} given twice (each would "
                          "run the same rows again)")
    return items


def _floats(name: str, text: str, rule) -> list[float]:
    items = _names(name, text)
    try:
        values = [float(x) for x in items]
    except ValueError:
        raise ConfigError(f"--{name} {text!r}: expected comma-separated numbers") from None
    if not all(rule(v) and math.isfinite(v) for v in values):
        raise ConfigError(f"--{name} {text!r}: every value must be {rule.__doc__}")
    if len(set(values)) < len(values):
        raise ConfigError(f"--{name} {text!r}: a value is given twice")
    return values


def _nonneg(v):
    """≥ 0"""
    return v >= 0


def _positive(v):
    """> 0"""
    return v > 0


def cmd_identify(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ofsmc._files import check_writable
    from ofsmc.ident import identify, write_urdf
    from ofsmc.robot import load_robot

    for target, what in ((args.out, "--out"), (args.urdf, "--urdf")):
        if target:
            check_writable(target, what=what)
    if args.urdf and not args.consistent:
        raise ConfigError("--urdf writes physical bodies only: add --consistent")
    robot_name = args.robot
    lock = _lock_option(args.lock)
    if robot_name is None:
        first = Path(args.files[0])
        if first.suffix != ".npz":
            raise ConfigError("--robot is needed for CSV files (a result file names its robot)")
        from ofsmc.sim import load_result

        meta = load_result(first).meta
        robot_name = (meta.get("scenario") or {}).get("robot") or meta.get("robot_source")
        if meta.get("robot_origin") == "path":  # the URDF the run was made with, not the
            # one the current folder holds under that name (its kinematics are checked too)
            made_with = Path(str(meta.get("robot_source")))
            robot_name = str(made_with if made_with.is_file()
                             else first.resolve().parent / made_with.name)
        if lock is None and meta.get("locked") is not None:
            lock = tuple(f"{k}={v}" for k, v in meta["locked"].items())
    from ofsmc.scenarios.base import lock_map

    robot = load_robot(robot_name, params="base", friction=args.friction,
                       armature=args.armature,
                       lock=None if lock is None else lock_map(lock))
    for flag, value in (("--prior", args.prior), ("--weight", args.weight)):
        if value is not None and not args.consistent:
            raise ConfigError(f"{flag} shapes the consistent solution only: add --consistent")
    if args.validate and args.holdout != 0.2:
        raise ConfigError("--holdout and --validate both choose the validation data: give one")
    prior = args.prior
    if prior not in (None, "urdf", "box"):
        from ofsmc.ident import read_parameters

        prior = read_parameters(prior)
    instruments = None
    if args.method == "iv":
        from ofsmc.scenarios import closed_loop_instruments

        instruments = closed_loop_instruments()
    ident = identify(args.files, robot, params=args.params, consistent=args.consistent,
                     cutoff=args.cutoff, held=not args.sampled_torque, method=args.method,
                     instruments=instruments, holdout=0.0 if args.validate else args.holdout,
                     validate=args.validate, prior=prior, weight=args.weight,
                     min_speed=args.min_speed)
    report = ident.to_dict()
    if args.out:
        report["out"] = str(ident.save(args.out))
    if args.urdf:
        report["urdf"] = str(write_urdf(robot, ident.pi, args.urdf))
    if args.json:
        from ofsmc._json import json_safe

        print(json.dumps(json_safe(report)))
        return 0
    kind = "physically consistent full" if ident.consistent else ident.params
    print(f"{robot.name}: {kind} parameters from {ident.samples} samples of "
          f"{len(args.files)} file(s); stacked regressor condition number "
          f"{ident.condition_number:.3g}")
    print("residual RMS per joint [N·m]: " + "  ".join(f"{x:.3g}" for x in ident.residual_rms))
    if ident.heldout_rms is not None:
        print(f"held-out RMS per joint [N·m] ({ident.heldout}, {ident.heldout_samples} "
              "samples): " + "  ".join(f"{x:.3g}" for x in ident.heldout_rms))
    else:
        print("no held-out data (--holdout 0): the residual above is on the fit's own data")
    if ident.slow:
        print(f"{100 * ident.slow:.2g} % of the rows were left out: their joint moved slower "
              f"than --min-speed {ident.min_speed:g} rad/s")
    if ident.bursts:
        print(f"{100 * ident.bursts:.2g} % of the samples were left out: their torque carried "
              "more than 10× its usual content above the cutoff (a burst the low-pass cannot "
              "follow)")
    if ident.unexplained:
        print(f"{100 * ident.unexplained:.2g} % of the rows were left out: the rigid-body "
              "model did not explain them (residual beyond 6 robust σ)")
    print(f"{ident.effective_samples:.0f} effective samples of {ident.samples} (σ from the HAC "
          f"sandwich over {ident.bandwidth} lags); the position noise reaching q̈ explains at "
          f"most {max(ident.noise_share, default=0.0):.1%} of a joint's torque")
    if ident.hausman:
        last = ident.iv_moves[-1] if ident.iv_moves else 0.0
        print(f"IV: {ident.iterations} iterations ("
              + ("converged" if ident.iv_converged else "not converged")
              + f": the last moved a parameter by {last:.2g} σ); {ident.hausman['verdict']}")
    if ident.consistent:
        moved = ident.moved or {}
        print(f"prior: {ident.prior}; divergence weight {ident.weight:.3g}"
              + (" (chosen on the held-out data)" if ident.weights_tried else "")
              + f"; the base parameters fit to {moved.get('base_misfit_sigma', 0):.2g} σ RMS")
        for b, name in enumerate(ident.joint_names[: len(moved.get('mass_change', []))]):
            share = (ident.unseen or {}).get("mass_share_unseen", {}).get(name, 0.0)
            print(f"  {name:24s} mass {moved['mass_change'][b]:+.1%} from the prior, divergence "
                  f"{moved['divergence'][b]:.3g}; {share:.0%} of its mass is unseen by the data")
        print(f"the data cannot see {(ident.unseen or {}).get('dimension', 0)} of "
              f"{(ident.unseen or {}).get('of', 0)} directions: there the prior decides")
    if ident.nonphysical_bodies:
        print("the unconstrained full solution leaves non-physical: "
              + ", ".join(ident.nonphysical_bodies))
    std = ident.std if ident.std is not None else [None] * len(ident.names)
    for name, value, sd in zip(ident.names, ident.theta, std, strict=False):
        print(f"  {name:32s} {value: .6g}" + ("" if sd is None else f"  ± {sd:.2g}"))
    for key in ("out", "urdf"):
        if key in report:
            print(f"{key}: {report[key]}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    import csv
    import io
    import platform
    import time

    from ofsmc.bench import RowCache, format_table, make_rows, parse_controller, run_rows
    from ofsmc.bench import robustness as rb
    from ofsmc.bench.sweep import DEFAULT_CONTROLLERS, DEFAULT_ROBOTS

    robust = args.robustness
    if robust:  # what the robustness sweep sets itself is refused by name, never dropped
        for flag, value in (("--noise", args.noise), ("--mismatch", args.mismatch),
                            ("--payload", args.payload), ("--adaptation", args.adaptation)):
            if value is not None:
                raise ConfigError(f"{flag} does not apply with --robustness: each axis is "
                                  "swept alone from the nominal run (exact model, no noise); "
                                  "use --axes")
    else:
        for flag, value in (("--axes", args.axes), ("--tolerance", args.tolerance),
                            ("--charts", args.charts)):
            if value is not None:
                raise ConfigError(f"{flag} applies to the robustness benchmark: add "
                                  "--robustness")
    def given(value, default: str) -> str:  # what the user set, even empty, is checked
        return default if value is None else value

    robots = _names("robots", given(args.robots, ",".join(
        rb.DEFAULT_ROBUSTNESS_ROBOTS if robust else DEFAULT_ROBOTS)))
    controllers = _names("controllers", given(args.controllers, ",".join(
        rb.DEFAULT_ROBUSTNESS_CONTROLLERS if robust else DEFAULT_CONTROLLERS)))
    seeds = args.seeds if args.seeds is not None else (3 if robust else 1)
    duration = args.duration if args.duration is not None else (10.0 if robust else 8.0)
    if args.velocity:
        from ofsmc.control.factory import STATE_FEEDBACK

        controllers = [f"{c}:{args.velocity}" if ":" not in c and c in STATE_FEEDBACK else c
                       for c in controllers]
    for c in controllers:
        parse_controller(c)
    if not duration > 0:
        raise ConfigError(f"--duration {duration} must be > 0")
    plants = tuple(x.lower() for x in _names("plants", given(args.plants, "pinocchio")))
    tolerance = rb.TOLERANCE if args.tolerance is None else args.tolerance
    if robust:
        if any((args.lock, args.friction, args.armature, args.repair_inertia, args.path)):
            raise ConfigError("--lock/--friction/--armature/--repair-inertia/--path do not "
                              "apply with --robustness (each axis from the nominal run)")
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise ConfigError(f"--tolerance {tolerance} must be a finite value > 0 [rad]")
        axes = (None if args.axes is None else _names("axes", args.axes))
        if axes is None and "mujoco" not in plants:
            axes = [a for a in rb.AXES if a not in rb.MUJOCO_AXES]
        rows = rb.make_robustness_rows(robots, controllers, axes=axes, seeds=seeds,
                                       duration=duration, plants=plants,
                                       integrator=args.integrator or "rk4")
    else:
        rows = make_rows(robots, controllers, seeds=seeds,
                         noise=_floats("noise", given(args.noise, "0,1"), _nonneg),
                         mismatch=_floats("mismatch", given(args.mismatch, "0.5"), _positive),
                         payload=_floats("payload", given(args.payload, "0"), _nonneg),
                         duration=duration, lock=_lock_option(args.lock),
                         friction=args.friction, armature=args.armature,
                         repair_inertia=args.repair_inertia, path=args.path or "auto",
                         plants=plants,
                         adaptation=(None if args.adaptation is None
                                     else _names("adaptation", args.adaptation)),
                         integrator=args.integrator or "rk4")
    if args.scheduler:
        from ofsmc.bench.executors import check_address

        check_address(args.scheduler)
    if args.csv:
        from ofsmc._files import check_writable

        check_writable(args.csv, what="--csv")
    cache = RowCache(None if args.cache.lower() == "none" else args.cache)
    progress = ProgressBar("bench", unit="row")

    t0 = time.perf_counter()
    finished = [0]

    def counting(done: int, total: int, row: dict) -> None:
        finished[0] = done
        progress(done, total, row)

    quiet = _DropDivergences()  # robustness: divergences are results, counted in the report
    if robust:
        logging.getLogger("ofsmc.sim.loop").addFilter(quiet)
    try:
        table = run_rows(rows, executor=args.executor, workers=args.workers,
                         scheduler=args.scheduler, cache=cache, progress=counting)
    except KeyboardInterrupt:
        from ofsmc._signals import exit_code

        kept = ("cached; the same command resumes from there" if cache.folder is not None
                else "not cached (--cache none)")
        print(f"\nofsmc: bench interrupted after {finished[0]} of {len(rows)} rows; finished "
              f"rows are {kept}; the interrupted ones are not results", file=sys.stderr)
        return exit_code()
    finally:
        logging.getLogger("ofsmc.sim.loop").removeFilter(quiet)
    wall = time.perf_counter() - t0
    if robust:
        return _robustness_report(args, table, rows, wall, tolerance)
    if args.csv:
        from pathlib import Path

        from ofsmc._files import atomic_write

        buf = io.StringIO()
        keys = [k for k in table[0] if k != "rms_error_joints"]
        writer = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(table)
        atomic_write(Path(args.csv), buf.getvalue())
    if args.json:
        print(json.dumps(table))
    else:
        print(format_table(table))
        n_div = sum(r["diverged"] for r in table)
        print(f"\n{len(table)} rows, {n_div} diverged; {wall:.1f} s wall on {args.workers} "
              f"{args.executor} worker(s), {platform.processor() or platform.machine()}, "
              f"{__import__('os').cpu_count()} cores")
    return 0


def _robustness_report(args, table, rows, wall: float, tolerance: float) -> int:
    """The robustness sweep's scores: printed (or ``--json``), ``--csv``, ``--charts DIR``."""
    import csv
    import io
    import platform
    from pathlib import Path

    from ofsmc._files import atomic_write
    from ofsmc.bench import robustness as rb

    scores = rb.scores(table, tolerance)
    robot_s = sum(r.duration for r in rows)

    def csv_text() -> str:
        buf = io.StringIO()
        keys = ["robot", "plant", "controller", "axis", "score", "critical", "unit",
                "tolerance"]
        writer = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(scores)
        return buf.getvalue()

    if args.csv:
        atomic_write(Path(args.csv), csv_text())
    if args.charts:
        folder = Path(args.charts)
        rb.write_charts(scores, folder)
        atomic_write(folder / "scores.json", json.dumps(scores, indent=1))
        atomic_write(folder / "scores.csv", csv_text())
        atomic_write(folder / "runs.json", json.dumps(table))
    if args.json:
        for s in scores:
            print(json.dumps(s))
        return 0
    print(rb.format_scores(scores))
    n_div = sum(r["diverged"] for r in table)
    print(f"\nscore: fraction of levels × seeds with no divergence and the worst joint's RMS "
          f"error after 1 s ≤ {tolerance:g} rad; (critical): the first level most seeds fail; "
          f"{n_div} of the runs diverged (failures, not errors)")
    print(f"{len(rows)} runs, {robot_s:.0f} robot-s in {wall:.1f} s wall: {robot_s / wall:.0f} "
          f"robot-s/s on {args.workers} {args.executor} worker(s), "
          f"{platform.processor() or platform.machine()}")
    return 0


def _print_headline(scn, result, what: str) -> None:
    """The run's first lines: scenario, robot, controller, ``what`` ran, status, message."""
    meta = result.meta
    print(f"{scn.name}: {meta.get('robot')} · {meta.get('controller')} · {what} · "
          f"status {result.status}" + (f" at t = {result.t_end:.3f} s" if result.status != "ok"
                                       else ""))
    if result.message:
        print(f"  {result.message}")


def _print_metrics(scn, result, m: dict) -> None:
    meta = result.meta
    _print_headline(scn, result, f"{scn.sim.duration:g} s at dt = {scn.sim.dt:g} s · seed "
                    f"{scn.sim.seed}")
    for w in meta.get("design", {}).get("warnings", []):
        print(f"  design warning: {w}")
    _print_joint_metrics(result, m)
    _print_run_trailer(meta)


def _print_joint_metrics(result, m: dict) -> None:
    """The per-joint table of a run's metrics."""
    names = result.meta.get("joint_names", [])
    rows = [("rms e1 [rad]", "rms_error", "{:.4g}"), ("max e1 [rad]", "max_error", "{:.4g}"),
            (f"rms e1 after {m['transient']:g} s", "rms_error_after", "{:.4g}"),
            ("rms τ [N·m]", "rms_torque", "{:.4g}"), ("max τ [N·m]", "max_torque", "{:.4g}"),
            ("chattering [N·m/s]", "chattering", "{:.4g}"),
            ("saturated", "saturated_fraction", "{:.1%}")]
    if "rms_velocity_error" in m:
        rows.append(("rms v̂ error [rad/s]", "rms_velocity_error", "{:.4g}"))
    width = max(12, *(len(str(n)) for n in names)) if names else 12
    print("  " + " " * 22 + "".join(f"{str(n)[:width]:>{width + 1}}" for n in names))
    for label, key, fmt in rows:
        print(f"  {label:22s}" + "".join(f"{fmt.format(x):>{width + 1}}" for x in m[key]))


def _print_run_trailer(meta: dict) -> None:
    path = {"compiled": "fused compiled loop", "pinocchio": "Pinocchio path",
            "step": "the controller's compiled step each sample"}.get(meta.get("path"), "?")
    plant = meta.get("plant") or {}
    engine = plant.get("engine", "pinocchio")
    integrator = plant.get("integrator", "RK4")
    substeps = meta.get("substeps", 1)
    integrator += f", {substeps} steps per sample" if substeps and substeps != 1 else ""
    if engine == "mujoco":
        fx = {k: v for k, v in (plant.get("effects") or {}).items() if any(v)}
        engine = f"MuJoCo {plant.get('version')} {integrator}" + (
            " with " + ", ".join(f"{k} {max(v):g}" for k, v in fx.items()) if fx else "")
    else:
        engine = f"{engine} {integrator}"
    rtf = meta.get("real_time_factor")
    rtf_text = f"{rtf:.1f}×" if isinstance(rtf, int | float) and math.isfinite(rtf) else \
        "not timed (too few samples ran)"
    print(f"  real-time factor {rtf_text} ({path}; "
          f"plant: {engine})")


def _finite_list(arr) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in arr]


class _StderrHandler(logging.Handler):
    """Writes to whatever ``sys.stderr`` is at the time (tests and callers may swap it)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
        except Exception:  # logging must never raise
            self.handleError(record)


def _preload() -> None:
    """Import the libraries a command loads robots and kernels with, an interrupt deferred
    until they are in: trimesh (under yourdfpy) wraps its optional imports in ``except
    BaseException``, so a Ctrl-C landing there would be swallowed and the command run on (or
    fail later on a half-imported module)."""
    from ofsmc._signals import deferred_interrupts

    with deferred_interrupts("loading the libraries") as received:
        import pinocchio  # noqa: F401
        import yourdfpy  # noqa: F401

        import ofsmc.scenarios  # noqa: F401
    if received:
        raise KeyboardInterrupt("interrupted while loading")
    from ofsmc._numba_cache import is_cold

    if is_cold():
        print("ofsmc: first use: compiling the numba kernels, once (about a minute for a run, "
              "1–2 min for paper or bench on 2 cores); later commands load them in about a "
              "second", file=sys.stderr, flush=True)
        _TICKER.start()


class _Ticker:
    """While the kernels compile, a line on stderr every 15 s (when progress is shown), until
    the first progress report or the end of the command."""

    def __init__(self) -> None:
        import threading

        self._stop = threading.Event()
        self._thread = None

    def start(self) -> None:
        import threading
        import time

        if progress_mode() == "none" or self._thread is not None:
            return
        t0 = time.monotonic()

        def run() -> None:
            while not self._stop.wait(15.0):
                print(f"ofsmc: still compiling ({time.monotonic() - t0:.0f} s)",
                      file=sys.stderr, flush=True)

        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()


_TICKER = _Ticker()


def run_console() -> None:
    """The ``ofsmc`` command (and ``python -m ofsmc``): :func:`main`, then exit with its code.
    An interrupted command (130, 143) leaves at once, after flushing its output: the work is
    saved by then, and the interpreter's own shutdown after a handled interrupt could end the
    process by SIGINT instead (seen 1 in 40 with cold kernels: exit −2 after "ofsmc:
    interrupted"), which a caller would read as a kill, not an orderly stop."""
    import os

    code = main()
    if code in (130, 143):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    raise SystemExit(code)


def main(argv: Sequence[str] | None = None) -> int:
    from ofsmc._signals import exit_code, terminate_as_interrupt

    try:
        # the handlers first: a signal at any moment of the start (imports included) stops
        # the command with 128 + the signal, never a traceback or a run that goes on
        with terminate_as_interrupt():
            parser = get_argument_parser()
            args = parser.parse_args(argv)
            root = logging.getLogger("ofsmc")
            if not root.handlers:  # the application, not the library, decides where
                handler = _StderrHandler()  # messages go
                handler.setFormatter(logging.Formatter("ofsmc: %(message)s"))
                root.addHandler(handler)
                root.setLevel(logging.WARNING)
            if args.command not in ("robots", "controllers"):
                _preload()
            try:
                code = int(args.func(args))
            finally:
                _TICKER.stop()
            from ofsmc._signals import pending_interrupt

            if pending_interrupt() and code == 0:  # one came while numba compiled and no
                raise KeyboardInterrupt  # checkpoint followed: the command still says so
            return code
    except OfsmcError as err:
        print(f"ofsmc: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ofsmc: interrupted", file=sys.stderr)
        return exit_code()
    except BrokenPipeError:  # `ofsmc ... | head`: the reader left; end quietly (128 + SIGPIPE)
        import os

        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass
        return 141


if __name__ == "__main__":
    raise SystemExit(main())
