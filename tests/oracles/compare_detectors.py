"""The colour detector with OpenCV's image operations against the scipy ones it replaced:
the features and the time per frame on the same rendered frames.

    python tests/oracles/compare_detectors.py [--frames N]

The frames are those of ``mmvs bench vision_rendered`` (the robot turning before the
target, RenderEngineVtk headless). Each implementation runs on every frame, in interleaved
rounds (the best round of each is printed), both as ``track_markers`` (the detector's own
path, regions) and ``detect_markers`` (the full-frame search).
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mmvs_drake.benchmarks.vision_rendered import _rendered_frames
from mmvs_drake.vision.camera_config import CameraSetup, camera_params
from mmvs_drake.vision.detector import detect_markers, track_markers
from oracles.detector import use_scipy


def _run(images: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, float, float]:
    regions = np.full((2, 4), -1)
    tracked, full, t_track, t_full = [], [], 0.0, 0.0
    for rgba in images:
        start = time.perf_counter()
        tracking = track_markers(rgba, regions)
        t_track += time.perf_counter() - start
        regions = tracking.regions
        tracked.append(tracking.features_px)
        start = time.perf_counter()
        full.append(detect_markers(rgba)[0])
        t_full += time.perf_counter() - start
    n = len(images)
    return np.array(tracked), np.array(full), t_track / n, t_full / n


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    params = camera_params(CameraSetup(noise_std_px=0.0))
    images, _, _ = _rendered_frames(args.frames, params, "RenderEngineVtk")
    best = {"opencv": [np.inf, np.inf], "scipy": [np.inf, np.inf]}
    results = {}
    for _ in range(args.rounds):
        for name in ("opencv", "scipy"):
            if name == "scipy":
                with use_scipy():
                    tracked, full, t_track, t_full = _run(images)
            else:
                tracked, full, t_track, t_full = _run(images)
            results[name] = (tracked, full)
            best[name] = [min(best[name][0], t_track), min(best[name][1], t_full)]
    for k, label in ((0, "track_markers"), (1, "detect_markers")):
        diff = np.abs(results["opencv"][k] - results["scipy"][k])
        print(
            f"{label}: max |Δ feature| = {np.nanmax(diff):.2e} px over {args.frames} frames; "
            f"opencv {best['opencv'][k] * 1e3:.2f} ms, scipy {best['scipy'][k] * 1e3:.2f} ms "
            "per frame (best of the rounds)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
