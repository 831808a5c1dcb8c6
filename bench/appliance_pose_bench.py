"""Appliance pose benchmark: perceived vs true poses of appliances, handles and knobs.

`python bench/appliance_pose_bench.py` (about 3 minutes on 2 cores) writes
`bench/results/appliance_pose.json`.

Each seed's warm-up kitchen is seen from two base poses (the scene's start pose, and in front of
the appliances) with a head scan (``SCAN_OFFSETS``, as ``ScanPerceiver`` does), first with every
door closed, then with each door swung to a random angle (0.1–1.5 rad; the cabinet's latch
released). The same frames go through both detectors (``yolo``, ``segmentation``) and both
versions of the pipeline:

- ``before``: the appliance pose from the plane fitted to its front (the body fit switched off);
- ``after``: the pose fitted to the appliance's box model (``fit_appliance_body``), fused over
  the views of the scan.

Reported per class: position error (3-D, metres) and, for appliances, yaw error (radians), as
median / p90 / max and the share within the targets (1.5 cm, 0.03 rad); ``missing`` counts parts
not perceived at all. Conditions: ``closed`` and ``open`` (one scan each) and ``kept``: what a
``ScanPerceiver`` holds after the closed scan and then the open one (fixtures kept from the best
estimate). Seconds per scan are the perception time (detection, placement, tracking) only.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from llmhrc.core.catalog import APPLIANCES, Kind, kind_of
from llmhrc.perception import pipeline
from llmhrc.perception.detectors import make_detector
from llmhrc.perception.pipeline import perceive_frame
from llmhrc.perception.tracking import LabelTracker, merge_scan
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.tasks import TASKS
from llmhrc.robot.sim.truth import true_scene
from llmhrc.runtime.perceive import SCAN_DISTANCE, SCAN_HEIGHT, SCAN_OFFSETS

POS_TARGET = 0.015
YAW_TARGET = 0.03
TASK = "warm_up_apple"


class _Cached:
    """A detector whose detections are computed once per frame (both versions see the same boxes)."""

    def __init__(self, det: object) -> None:
        self.det, self.name, self.cache = det, det.name, {}  # type: ignore[attr-defined]

    def detect(self, frame: object) -> list:
        key = id(frame)
        if key not in self.cache:
            self.cache[key] = self.det.detect(frame)  # type: ignore[attr-defined]
        return self.cache[key]


def _scan_frames(robot: SimHSR) -> list:
    """The frames of a head scan, as ``scan_scene`` takes them."""
    x, y, yaw = robot.base_pose()
    fwd, left = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    out = []
    for off in SCAN_OFFSETS:
        p = np.array([x, y]) + fwd * SCAN_DISTANCE + left * off
        robot.look_at((float(p[0]), float(p[1]), SCAN_HEIGHT))
        out.append((robot.camera_frame(segmentation=True), robot.base_pose()))
    return out


def _perceive(frames: list, detector: object) -> tuple[dict, float]:
    """``scan_scene``'s perception on recorded frames: labelled percepts and seconds taken."""
    t = time.perf_counter()
    tracker = LabelTracker()
    for frame, base in frames:
        tracker.update(perceive_frame(detector, frame), base)  # type: ignore[arg-type]
    labelled = tracker.relabel(frames[-1][1])
    return labelled, time.perf_counter() - t


def _errors(labelled: dict, truth: object) -> dict:
    out = {}
    for o in truth.objects:  # type: ignore[attr-defined]
        k = kind_of(o.cls)
        if k not in (Kind.APPLIANCE, Kind.HANDLE, Kind.KNOB):
            continue
        p = labelled.get(o.name)
        if p is None:
            out[o.name] = None
            continue
        e = {"pos": float(np.linalg.norm(np.asarray(p.position) - o.p))}
        if k is Kind.APPLIANCE:
            e["yaw"] = float(abs((p.yaw - o.yaw + np.pi) % (2 * np.pi) - np.pi))
        out[o.name] = e
    return out


def _set_doors(robot: SimHSR, angles: dict[str, float]) -> None:
    w = robot.world
    m, d = w.model, w.data
    for a, lt in w.latches.items():  # the cabinet: released from its latch, free to stay open
        m.jnt_range[lt.joint, 1] = APPLIANCES[a].open_limit
        m.jnt_stiffness[lt.joint] = 0.0
        lt.latched, lt.popped = False, True
    for a, ang in angles.items():
        d.qpos[m.jnt_qposadr[m.joint(f"{a}_door").id]] = ang
        d.qvel[m.jnt_dofadr[m.joint(f"{a}_door").id]] = 0.0
    import mujoco

    mujoco.mj_forward(m, d)


def run_seed(seed: int) -> list[dict]:
    yolo, seg = make_detector("yolo", threads=1), make_detector("segmentation")
    spec = TASKS[TASK].scene_spec(seed)
    rng = np.random.default_rng(1000 + seed)
    angles = {a: float(rng.uniform(0.1, 1.5)) for a in spec.appliances}
    mid_y = float(np.mean([s.y for s in spec.appliances.values()]))
    bases = {"start": spec.base, "appliances": (spec.base[0], float(np.clip(mid_y, -0.9, 0.9)), spec.base[2])}
    rows = []
    for where, base in bases.items():
        with SimHSR(replace(spec, base=base)) as robot:
            closed = _scan_frames(robot)
            truth_closed = true_scene(robot.world)
            _set_doors(robot, angles)
            opened = _scan_frames(robot)
            truth_open = true_scene(robot.world)
            doors = {a: robot.world.joint(f"{a}_door") for a in spec.appliances}
        for det in (_Cached(yolo), _Cached(seg)):
            for version in ("before", "after"):
                fit = pipeline.fit_appliance_body
                if version == "before":
                    pipeline.fit_appliance_body = lambda *a, **k: None  # the front-plane estimate
                try:
                    first, t1 = _perceive(closed, det)
                    second, t2 = _perceive(opened, det)
                finally:
                    pipeline.fit_appliance_body = fit
                kept = merge_scan(merge_scan({}, first), second)
                rows.append(
                    {
                        "seed": seed,
                        "view": where,
                        "detector": det.name,
                        "version": version,
                        "doors": doors,
                        "seconds": [t1, t2],
                        "closed": _errors(first, truth_closed),
                        "open": _errors(second, truth_open),
                        "kept": _errors(kept, truth_open),
                    }
                )
    return rows


def _stats(vals: list[float], target: float) -> dict:
    a = np.array(vals)
    if not len(a):
        return {"n": 0}
    return {
        "n": len(a),
        "median": round(float(np.median(a)), 4),
        "p90": round(float(np.percentile(a, 90)), 4),
        "max": round(float(a.max()), 4),
        "within_target": round(float(np.mean(a <= target)), 3),
    }


def summarise(rows: list[dict]) -> dict:
    out: dict = {}
    for det in ("yolo", "segmentation"):
        for version in ("before", "after"):
            rs = [r for r in rows if r["detector"] == det and r["version"] == version]
            block: dict = {"seconds_per_scan_median": round(float(np.median([t for r in rs for t in r["seconds"]])), 3)}
            for cond in ("closed", "open", "kept"):
                per: dict = {}
                names = sorted({n for r in rs for n in r[cond]})
                for n in names:
                    es = [r[cond][n] for r in rs]
                    got = [e for e in es if e is not None]
                    s = {"pos": _stats([e["pos"] for e in got], POS_TARGET), "missing": len(es) - len(got)}
                    if kind_of(n) is Kind.APPLIANCE:
                        s["yaw"] = _stats([e["yaw"] for e in got], YAW_TARGET)
                    per[n] = s
                block[cond] = per
            out.setdefault(det, {})[version] = block
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("bench/results/appliance_pose.json"))
    args = ap.parse_args()
    t = time.perf_counter()
    with Pool(args.workers) as pool:
        rows = [r for rs in pool.map(run_seed, range(args.seeds)) for r in rs]
    result = {
        "task": TASK,
        "seeds": args.seeds,
        "targets": {"position_m": POS_TARGET, "yaw_rad": YAW_TARGET},
        "summary": summarise(rows),
        "rows": rows,
        "wall_seconds": round(time.perf_counter() - t, 1),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    for det, vs in result["summary"].items():
        for version, block in vs.items():
            print(f"{det:12s} {version:6s} {block['seconds_per_scan_median']:.2f} s/scan")
            for cond in ("closed", "open", "kept"):
                for n, s in block[cond].items():
                    yaw = (
                        f" yaw med {s['yaw']['median']:.3f} p90 {s['yaw']['p90']:.3f}"
                        if "yaw" in s and s["yaw"]["n"]
                        else ""
                    )
                    pos = s["pos"]
                    if pos["n"]:
                        print(
                            f"   {cond:6s} {n:17s} pos med {pos['median']:.3f} p90 {pos['p90']:.3f} "
                            f"ok {pos['within_target']:.2f}{yaw} missing {s['missing']}"
                        )
    print(f"{result['wall_seconds']} s -> {args.out}")


if __name__ == "__main__":
    main()
