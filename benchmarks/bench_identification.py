"""Is identification's uncertainty calibrated, is IV worth it, and does the consistent solution
survive a wrong prior? A Monte Carlo on data from another engine (README "Identification").

For each robot (Panda, UR5) and seed: 20 s of AOFBSMC on the optimized excitation trajectory
with **MuJoCo as the plant**, adding joint damping 0.3 N·m·s/rad, armature 0.05 kg·m² and dry
friction loss 0.3 N·m on every joint (``PlantConfig``), at 1 kHz, with **torque noise of 1 %**
of each joint's RMS torque (σ_τ, on the applied torque) and positions **quantized to 1e-5 rad**
(an encoder of 2π/1e-5 counts). Identified with friction and armature (``friction=True,
armature=True``: the truth's damping as F_v, its friction loss as F_c, its armature as I_a),
held-out validation on the last 20 % of the log, then:

- **LS** and **IV** (IDIM-IV, instruments from the closed loop simulated with the estimate):
  the share of base parameters within 3σ of the truth (σ: the HAC sandwich; the classical
  σ beside it), IV's bias in σ units (mean over seeds of (θ̂ − θ)/σ, median over parameters),
  the Durbin–Wu–Hausman verdict;
- **consistent**, from a prior 30 % wrong (every body's mass and its inertia about the centre
  of mass each scaled by 1 ± 0.3, random signs per seed; centres of mass kept; joint terms 0):
  the median relative body-mass error, the held-out torque RMS on a *different* run (8 s of the
  sum-of-sines reference, another noise seed) against the true model's, and the smallest
  eigenvalue of every body's pseudo-inertia relative to its true one.

Run: ``python benchmarks/bench_identification.py [--seeds 30] [--workers 2] [--out DIR]``;
each seed's numbers are kept in ``DIR/<robot>-<seed>.json`` (a rerun reuses them), the tables
are printed as Markdown and written to ``DIR/tables.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _timing import run_jobs

ROBOTS = ("panda", "ur5")
DURATION, HELD_DURATION = 20.0, 8.0
DAMPING, ARMATURE, FRICTIONLOSS = 0.3, 0.05, 0.3
TORQUE_NOISE = 0.01
QUANTUM = 1e-5
PRIOR_ERROR = 0.3


def scenario(robot: str, kind: str, duration: float, seed: int, sigma_tau):
    from ofsmc.scenarios import default_scenario
    from ofsmc.sim import NoiseConfig, PlantConfig

    scn = default_scenario(robot, "aofbsmc")
    noise = NoiseConfig(sigma_tau=tuple(float(x) for x in sigma_tau) or 0.0,
                        counts_per_rev=round(2 * np.pi / QUANTUM))
    return dataclasses.replace(
        scn, reference=dataclasses.replace(scn.reference, kind=kind),
        sim=dataclasses.replace(scn.sim, duration=duration, noise=noise, seed=seed),
        plant=PlantConfig(engine="mujoco", damping=DAMPING, armature=ARMATURE,
                          frictionloss=FRICTIONLOSS))


def torque_rms(robot: str) -> np.ndarray:
    """Each joint's RMS torque on the noise-free excitation run (sets the 1 % noise)."""
    from ofsmc.scenarios import run_scenario

    res = run_scenario(scenario(robot, "excitation", DURATION, 0, ()), design=False)
    return np.sqrt(np.mean(res.signals["tau"] ** 2, axis=0))


def wrong_prior(pi: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Every body's mass and inertia about its centre of mass scaled by 1 ± 0.3."""
    from ofsmc.robot.pseudo_inertia import scaled_bodies

    f = 1 + PRIOR_ERROR * rng.choice([-1.0, 1.0], size=(pi.size // 10, 2))
    return scaled_bodies(pi, f[:, 0], f[:, 1])


def one_seed(robot_name: str, seed: int, sigma_tau: np.ndarray, weight=None) -> dict:
    import ofsmc
    from ofsmc.errors import IdentificationError
    from ofsmc.ident import identify, load_log, predict_torque
    from ofsmc.ident.solve import _as_kind, _extended_base
    from ofsmc.robot.pseudo_inertia import min_eigenvalues
    from ofsmc.scenarios import closed_loop_instruments, run_scenario

    robot = ofsmc.load_robot(robot_name, params="base", friction=True, armature=True)
    full = _as_kind(robot, "full")
    nv, nb = robot.nv, robot.pi.size // 10
    truth = np.concatenate([full.pi, np.full(nv, DAMPING), np.full(nv, FRICTIONLOSS),
                            np.full(nv, ARMATURE)])
    pbase = _extended_base(full)
    base_true = pbase.regroup @ truth
    out: dict = {"robot": robot_name, "seed": seed}
    with tempfile.TemporaryDirectory() as tmp:
        fit = run_scenario(scenario(robot_name, "excitation", DURATION, 1000 + seed, sigma_tau),
                           design=False).save(Path(tmp) / "fit.npz")
        other = run_scenario(scenario(robot_name, "exciting", HELD_DURATION, 5000 + seed,
                                      sigma_tau), design=False).save(Path(tmp) / "held.npz")
        held = load_log(other, robot)
        t0 = time.perf_counter()
        ls = identify([fit], robot)
        out["ls_seconds"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        try:
            iv = identify([fit], robot, method="iv", instruments=closed_loop_instruments())
        except IdentificationError as err:  # counted, not hidden
            out["iv_error"] = str(err)
            iv = None
        out["iv_seconds"] = time.perf_counter() - t0
        rng = np.random.default_rng(seed)
        prior = np.concatenate([wrong_prior(full.pi, rng), np.zeros(3 * nv)])
        t0 = time.perf_counter()
        cons = identify([fit], robot, consistent=True, prior=prior, weight=weight)
        out["consistent_seconds"] = time.perf_counter() - t0
        for label, ident in (("ls", ls), ("iv", iv)):
            if ident is None:
                continue
            out[f"{label}_z"] = ((ident.theta - base_true) / ident.std).tolist()
            if ident.std_classical is not None:
                out[f"{label}_z_classical"] = ((ident.theta - base_true)
                                               / ident.std_classical).tolist()
            out[f"{label}_heldout"] = np.asarray(ident.heldout_rms).tolist()
            out[f"{label}_bandwidth"] = ident.bandwidth
            out[f"{label}_effective"] = ident.effective_samples
        out["hausman"] = iv.hausman if iv else None
        out["iv_iterations"] = iv.iterations if iv else None
        out["iv_moves"] = iv.iv_moves if iv else None
        out["samples"] = ls.samples
        mass = cons.pi[::10]
        out["mass_error"] = (np.abs(mass - full.pi[::10]) / full.pi[::10]).tolist()
        out["prior_mass_error"] = (np.abs(prior[: 10 * nb: 10] - full.pi[::10])
                                   / full.pi[::10]).tolist()
        eig, eig_true = np.empty((1, nb)), np.empty((1, nb))
        min_eigenvalues(np.ascontiguousarray(cons.pi.reshape(1, nb, 10)), eig)
        min_eigenvalues(np.ascontiguousarray(full.pi.reshape(1, nb, 10)), eig_true)
        out["min_eig_ratio"] = (eig[0] / eig_true[0]).tolist()
        out["weight"] = cons.weight
        out["unseen"] = cons.unseen
        for label, ident in (("base", ls), ("consistent", cons)):
            p, m = predict_torque(ident, robot, held)
            out[f"other_{label}"] = np.sqrt(np.mean((p - m) ** 2, axis=0)).tolist()
        true_ident = dataclasses.replace(cons, theta=truth)
        p, m = predict_torque(true_ident, robot, held)
        out["other_truth"] = np.sqrt(np.mean((p - m) ** 2, axis=0)).tolist()
        out["base_names"] = list(ls.names)
    return out


def _work(job) -> dict:
    robot, seed, sigma_tau, path, weight = job
    rec = one_seed(robot, seed, np.asarray(sigma_tau), weight)
    tmp = Path(f"{path}.tmp")
    tmp.write_text(json.dumps(rec))
    tmp.replace(path)
    return rec


def tables(records: list[dict]) -> str:
    lines = [
        "| robot | seeds | base params | within 3σ: LS (classical σ) | within 3σ: IV | "
        "σ_HAC/σ_classical | IV bias [σ], median | Hausman: LS biased in | IV iterations |",
        "|---|---|---|---|---|---|---|---|---|"]
    for robot in ROBOTS:
        rs = [r for r in records if r["robot"] == robot]
        if not rs:
            continue
        z_ls = np.array([r["ls_z"] for r in rs])
        z_lc = np.array([r["ls_z_classical"] for r in rs])
        ivs = [r for r in rs if r.get("iv_z") is not None]
        z_iv = np.array([r["iv_z"] for r in ivs])
        ratio = np.median(z_lc / z_ls)
        bias = np.median(np.abs(z_iv.mean(axis=0)))
        biased = sum(bool(r["hausman"]["biased"]) for r in ivs)
        failed = len(rs) - len(ivs)
        lines.append(
            f"| {robot} | {len(rs)} | {z_ls.shape[1]} | {np.mean(np.abs(z_ls) <= 3):.1%} "
            f"({np.mean(np.abs(z_lc) <= 3):.1%}) | {np.mean(np.abs(z_iv) <= 3):.1%}"
            + (f" ({failed} refused)" if failed else "") + f" | "
            f"{ratio:.2f} | {bias:.2f} | {biased}/{len(ivs)} | "
            f"{np.median([r['iv_iterations'] for r in ivs]):.0f} |")
    lines += ["", "| robot | prior's mass error, median | consistent: body-mass error, median "
              "(worst seed's median) | held-out τ RMS, consistent / true model | "
              "min λ(J) / true, worst body | weight λ, median |", "|---|---|---|---|---|---|"]
    for robot in ROBOTS:
        rs = [r for r in records if r["robot"] == robot]
        if not rs:
            continue
        med = [np.median(r["mass_error"]) for r in rs]
        prior = [np.median(r["prior_mass_error"]) for r in rs]
        ratio = [np.sqrt(np.mean(np.square(r["other_consistent"])))
                 / np.sqrt(np.mean(np.square(r["other_truth"]))) for r in rs]
        lines.append(
            f"| {robot} | {np.median(prior):.0%} | {np.median(med):.1%} ({max(med):.1%}) | "
            f"{np.median(ratio):.3f} (worst {max(ratio):.3f}) | "
            f"{min(min(r['min_eig_ratio']) for r in rs):.2g} | "
            f"{np.median([r['weight'] for r in rs]):.2g} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="out/bench-identification")
    parser.add_argument("--weight", type=float, default=None,
                        help="the consistent solution's divergence weight (default: chosen on "
                        "the held-out data)")
    args = parser.parse_args(argv)
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    jobs = []
    for robot in args.robots.split(","):
        rms_file = folder / f"{robot}-rms.json"
        if not rms_file.exists():
            rms_file.write_text(json.dumps(torque_rms(robot).tolist()))
        sigma = (TORQUE_NOISE * np.array(json.loads(rms_file.read_text()))).tolist()
        jobs += [(robot, s, sigma, str(folder / f"{robot}-{s}.json"), args.weight)
                 for s in range(args.seeds) if not (folder / f"{robot}-{s}.json").exists()]
    run_jobs(_work, jobs, args.workers, lambda rec: f"{rec['robot']} seed {rec['seed']}")
    records = [json.loads(p.read_text()) for p in sorted(folder.glob("*-[0-9]*.json"))
               if p.stem.rsplit("-", 1)[0] in args.robots.split(",")
               and int(p.stem.rsplit("-", 1)[1]) < args.seeds]
    text = tables(records)
    (folder / "tables.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
