"""Perception benchmark: YOLO (onnxruntime) detection time per frame, and the whole perceive step.

`python bench/perception_bench.py --out bench/results/perception.json`. Medians over rendered frames.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from llmhrc.perception.detectors import make_detector
from llmhrc.perception.pipeline import perceive_frame
from llmhrc.robot.sim import dataset
from llmhrc.robot.sim.camera import HeadCamera
from llmhrc.robot.sim.world import World


def frames(n_scenes: int, views: int) -> list:
    out = []
    for s in range(n_scenes):
        seed = dataset.SPLIT_SEEDS["test"] + 70_000 + s
        world = World(dataset.varied_spec(seed))
        world.step(150)
        cam = HeadCamera(world.model, instances=world.instance_of_geom)
        rng = np.random.default_rng(seed)
        for _ in range(views):
            dataset.place_camera(world, rng)
            out.append(cam.frame(world.data, segmentation=True))
        cam.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("bench/results/perception.json"))
    ap.add_argument("--weights", type=Path, default=None)
    ap.add_argument("--scenes", type=int, default=10)
    args = ap.parse_args()
    fs = frames(args.scenes, 4)
    yolo = make_detector("yolo", args.weights, threads=2)
    seg = make_detector("segmentation")
    yolo.detect(fs[0])  # warm-up
    det_t, per_yolo, per_seg = [], [], []
    for f in fs:
        t = time.perf_counter()
        yolo.detect(f)
        det_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        perceive_frame(yolo, f)
        per_yolo.append(time.perf_counter() - t)
        t = time.perf_counter()
        perceive_frame(seg, f)
        per_seg.append(time.perf_counter() - t)
    med = statistics.median
    result = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "frames": len(fs),
        "yolo_detect_ms_median": round(1000 * med(det_t), 2),
        "yolo_detect_ms_p90": round(1000 * float(np.percentile(det_t, 90)), 2),
        "target_detect_ms": 15.0,
        "perceive_frame_yolo_ms_median": round(1000 * med(per_yolo), 2),
        "perceive_frame_segmentation_ms_median": round(1000 * med(per_seg), 2),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
