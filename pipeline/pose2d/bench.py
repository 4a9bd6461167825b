"""Speed of the 2D estimator: `pose2d_ms_per_person_view`, the median wall time of one person in
one view (two BlazePose passes, crop sampling included; image decoding, done once per view and
frame, excluded), on the real BasketBall crops when ../shared is there, else on a synthetic image
(the network's cost does not depend on the content).

    python -m pipeline.pose2d.bench [--threads 2] [--repeats 20]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from sim.errors import cli_entry

EXAMPLE = Path(__file__).resolve().parents[3] / "shared" / "licampose_examples" / "BasketBall_example"


def _crops():
    """(image, crop) pairs: person 001 in each real view, or one synthetic crop."""
    from PIL import Image

    from pipeline.pose2d.crops import Crop, box_in_view, crop_from_box, extent_box

    if EXAMPLE.is_dir():
        from pipeline.io.licampose import load_licampose
        from pipeline.pose2d.licampose import frame_images

        fr = load_licampose(EXAMPLE)
        images = frame_images(EXAMPLE, fr)
        out = []
        for img, cam in zip(images, fr.cameras):
            bx = box_in_view(cam, extent_box(fr.person_points[0]))
            if bx is not None:
                out.append((img, crop_from_box(*bx)))
        return out, "real BasketBall crops (person 001)"
    rng = np.random.default_rng(0)
    img = Image.fromarray(rng.integers(0, 255, (1536, 2048, 3), dtype=np.uint8))
    return [(img, Crop(center=(1000.0, 800.0), size=250.0))], "synthetic image"


def run(threads: int = 2, repeats: int = 20) -> dict:
    from pipeline.pose2d.estimator import BlazePoseEstimator

    est = BlazePoseEstimator(num_threads=threads)
    crops, source = _crops()
    for img, crop in crops:          # warm-up (XNNPACK packs weights on the first call)
        est.estimate(img, crop)
    times = []
    for i in range(repeats):
        img, crop = crops[i % len(crops)]
        t = time.perf_counter()
        est.estimate(img, crop)
        times.append(time.perf_counter() - t)
    # the minimum shows the cost without other processes' interference on a shared machine
    return {"pose2d_ms_per_person_view": 1000 * float(np.median(times)),
            "pose2d_ms_per_person_view_min": 1000 * float(np.min(times)), "pose2d_bench_threads": threads,
            "pose2d_bench_source": source}


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pipeline.pose2d.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args(argv)
    for k, v in run(args.threads, args.repeats).items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
