"""Does this machine compute the study's bytes, networks included? (sim.numerics, sim.fingerprint)

    python -m pipeline.fingerprint     # sim.fingerprint's digests + one training step of each study network

sim.fingerprint checks a tiny simulation and a generic 3D-convolution training step. That was not
enough: session 12's VM passed it and still trained other PointPillars weights than session 11's
from the same code and data (docs/benchmarks.md "Session 12"). This command adds one seeded
training step (forward, loss, backward) of each network the study trains, on the study's 2
threads and with the layers and layouts the stages use: the fast pose network with its
channels-last body and soft-argmax read-out (grid 16, two synthetic persons), and PointPillars
(one synthetic frame). Prints one JSON line; exit status 1 when a digest differs from the
reference below (then `dvc repro` here gives other bytes than the committed ones; every run here is
still deterministic), naming the parts that differ.
"""
from __future__ import annotations

import argparse
import hashlib
import sys

# Computed with the caps in force and the pinned package versions of pyproject.toml, on machines
# whose `dvc repro` gives every committed output byte for byte: the session-12 VM (AMD EPYC family
# 25 model 1) and the session-16 VM (AMD EPYC family 26 model 2, with AVX-512, capped). Their
# PointPillars steps differ in the last bits (not traced: likely a kernel blocking that follows the
# CPU's caches, at the fingerprint's small 60 x 40 cell grid), while the study's full detector
# training gives the same weights on both (md5 c02e333e); so either digest is accepted.
REFERENCE = {"pose_step": "8c624228e045", "detect_step": ("324c1e006190", "1a921ede369f")}


def _digest(tensors) -> str:
    h = hashlib.md5()
    for t in tensors:
        h.update(t.detach().contiguous().numpy().tobytes())
    return h.hexdigest()[:12]


def pose_step_digest() -> str:
    import torch

    from pipeline.pose.estimator import PoseEstimator
    from pipeline.pose.nets import PoseModelConfig
    from pipeline.pose.samples import encode_batch, synthetic_sample
    from pipeline.pose.train import l1_joint_loss
    from pipeline.pose.volume import CubeConfig

    cube = CubeConfig(grid=16, lidar_features="coords", sigma_m=0.08)
    batch = encode_batch([synthetic_sample(0, i) for i in range(2)], cube)
    torch.manual_seed(0)
    est = PoseEstimator(PoseModelConfig(), cube)
    with torch.no_grad():   # the output layer starts at zero; scores must reach every layer
        est.net.out.weight.copy_(torch.randn(est.net.out.weight.shape, generator=torch.Generator().manual_seed(1)) * 0.01)
    joints, entropy = est(batch["occupancy"], batch["heatmaps"], batch["center"])
    (l1_joint_loss(joints, batch["target"]) + 0.01 * entropy.mean()).backward()
    return _digest([batch["heatmaps"], batch["occupancy"], joints, entropy] + [p.grad for p in est.parameters()])


def detect_step_digest() -> str:
    import numpy as np

    from pipeline.detect.config import DetectorConfig
    from pipeline.detect.ground import estimate_ground
    from pipeline.detect.pointpillars import build_model, point_features, prepare_cloud
    from pipeline.detect.synthetic import SyntheticDataset
    from pipeline.detect.train import build_targets, detection_loss, frame_arrays

    cfg = DetectorConfig.from_dict({"x_range": [-4.8, 4.8], "y_range": [-3.2, 3.2]})
    frame = SyntheticDataset(7, 1, court=(8, 5), num_points=8000, num_people=3).frame(0)
    points, intensity, boxes = frame_arrays(frame)
    ground = estimate_ground(points, seed=cfg.seed)
    cloud = prepare_cloud(points, intensity, cfg, ground)
    model = build_model(cfg)
    heat, reg = model(point_features([cloud], cfg), 1)
    heat_t, reg_t, mask = build_targets([np.asarray(boxes)], [cloud.ground], cfg)
    loss, _ = detection_loss(heat, reg, heat_t, reg_t, mask)
    loss.backward()
    return _digest([heat, reg] + [p.grad for p in model.parameters() if p.grad is not None])


def network_digests(threads: int = 2) -> dict:
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        return {"pose_step": pose_step_digest(), "detect_step": detect_step_digest()}
    finally:
        torch.set_num_threads(before)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pipeline.fingerprint", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.parse_args(argv)
    from sim import fingerprint as simfp

    got = {"simulation": simfp.simulation_digest(), "training_step": simfp.training_step_digest(),
           **network_digests()}
    return simfp.report(got, {**simfp.REFERENCE, **REFERENCE})

if __name__ == "__main__":
    sys.exit(main())
