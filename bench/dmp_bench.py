"""DMP benchmark: fit + rollout of a 500-sample 7-D pose demonstration, ours vs movement-primitives.

Run with ``python bench/dmp_bench.py --out FILE`` (movement-primitives is a dev dependency); results go
to a JSON file and are printed. Both are configured alike: 15 weights per dimension, alpha_y 25,
beta_y 6.25, phase 0.01 at the end, semi-implicit Euler at the demonstration's step
(movement-primitives: ``int_dt = dt``, ``euler-cython`` / ``cython`` steps). Quote medians: these
machines are shared and noisy.

The two integrators differ in one detail: movement-primitives takes each step's forcing term at the
step's end, ours at its start. So they agree closely at a fine step (also reported), while at the
demonstration's step the disagreement is movement-primitives' larger integration error (the
reproduction errors against the demonstration are reported for both).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path

import numpy as np

from llmhrc.dmp import CartesianDMP, PoseTrajectory
from llmhrc.dmp.cartesian import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat

TARGET_RATIO = 30.0
TARGET_OURS_MS = 2.0
TARGET_AGREEMENT_MM = 0.5


def demonstration(n: int = 500, duration: float = 2.0) -> PoseTrajectory:
    """A smooth reach (0.4 m) with a 0.1-m lift and a 1.2-rad turn of the wrist, at rest at both ends."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    pos = np.stack([0.5 + 0.4 * mj, -0.1 + 0.2 * mj, 0.8 + 0.1 * mj + 0.1 * np.sin(np.pi * mj) ** 2], axis=1)
    down = np.array([0.0, 1.0, 0.0, 0.0])
    quat = quat_multiply(rotvec_to_quat((1.2 * mj)[:, None] * np.array([0.6, 0.0, 0.8])), down)
    return PoseTrajectory(t, pos, quat)


def ours(demo: PoseTrajectory, dt: float | None = None) -> np.ndarray:
    """Fit and roll out our Cartesian DMP; (n, 7) positions + quaternions."""
    out = CartesianDMP().fit(demo.times, demo.positions, demo.quaternions).rollout(dt=dt)
    return np.hstack([out.positions, out.quaternions])


def theirs(demo: PoseTrajectory, dt: float | None = None) -> np.ndarray:
    """Fit and roll out movement-primitives' CartesianDMP configured like ours; (n, 7)."""
    from movement_primitives.dmp import CartesianDMP as MPCartesianDMP

    step = float(demo.times[1] - demo.times[0]) if dt is None else dt
    dmp = MPCartesianDMP(execution_time=float(demo.times[-1]), dt=step, n_weights_per_dim=15, int_dt=step)
    dmp.imitate(demo.times, np.hstack([demo.positions, demo.quaternions]))
    return dmp.open_loop(step_function="euler-cython", quaternion_step_function="cython")[1]


def median_ms(fn: Callable[[], object], reps: int) -> float:
    fn()  # warm-up: imports, caches
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def disagreement(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Max position (mm) and orientation (mrad) difference over the samples both have."""
    n = min(len(a), len(b))
    pos = np.abs(a[:n, :3] - b[:n, :3]).max() * 1e3
    rot = np.linalg.norm(quat_to_rotvec(quat_multiply(a[:n, 3:], quat_conjugate(b[:n, 3:]))), axis=1).max() * 1e3
    return round(float(pos), 4), round(float(rot), 4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("bench/results/dmp.json"))
    ap.add_argument("--reps", type=int, default=21)
    args = ap.parse_args()

    demo = demonstration()
    demo_pose = np.hstack([demo.positions, demo.quaternions])
    ours_ms = median_ms(lambda: ours(demo), args.reps)
    theirs_ms = median_ms(lambda: theirs(demo), args.reps)
    a, b = ours(demo), theirs(demo)
    fine = float(demo.times[1] - demo.times[0]) / 10
    pos_mm, rot_mrad = disagreement(a, b)
    fine_pos_mm, fine_rot_mrad = disagreement(ours(demo, fine), theirs(demo, fine))
    ours_err, theirs_err = disagreement(a, demo_pose), disagreement(b, demo_pose)
    ratio = theirs_ms / ours_ms
    result = {
        "machine": {
            "cpus": os.cpu_count(),
            "load_average_1min": round(os.getloadavg()[0], 2),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "movement_primitives": version("movement-primitives"),
        },
        "demonstration": {"samples": len(demo.times), "duration_s": float(demo.times[-1]), "dims": 7},
        "reps": args.reps,
        "ours_fit_rollout_ms_median": round(ours_ms, 3),
        "movement_primitives_fit_rollout_ms_median": round(theirs_ms, 3),
        "speed_ratio": round(ratio, 1),
        "max_position_disagreement_mm": pos_mm,
        "max_orientation_disagreement_mrad": rot_mrad,
        "max_position_disagreement_mm_at_dt_over_10": fine_pos_mm,
        "max_orientation_disagreement_mrad_at_dt_over_10": fine_rot_mrad,
        "reproduction_error_ours": {"position_mm": ours_err[0], "orientation_mrad": ours_err[1]},
        "reproduction_error_movement_primitives": {"position_mm": theirs_err[0], "orientation_mrad": theirs_err[1]},
        "targets": {
            "speed_ratio_min": TARGET_RATIO,
            "ours_ms_max": TARGET_OURS_MS,
            "position_agreement_mm_max": TARGET_AGREEMENT_MM,
            "met_speed": bool(ratio >= TARGET_RATIO and ours_ms <= TARGET_OURS_MS),
            "met_agreement_at_demo_dt": bool(pos_mm <= TARGET_AGREEMENT_MM),
            "met_agreement_at_dt_over_10": bool(fine_pos_mm <= TARGET_AGREEMENT_MM),
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
