"""The end-to-end frame benchmark returns a positive, finite time on a tiny dataset."""
import math

import pytest

from sim.errors import UserError
from tests.simdata import tiny_dataset  # noqa: F401  (session fixture: a tiny simulated dataset)


def test_frame_bench_tiny(tiny_dataset):  # noqa: F811
    from pipeline.frame_bench import run

    out = run(data=tiny_dataset, repeats=1, threads=1, detector_checkpoint=None, pose_checkpoint=None)
    t = out["frame_end_to_end_s"]
    assert math.isfinite(t) and t > 0
    parts = out["frame_detect_s"] + out["frame_pose2d_s"] + out["frame_pose3d_s"]
    assert parts == pytest.approx(t, rel=1e-6)
    assert "clustering" in out["frame_bench_detector"] and "untrained" in out["frame_bench_pose_net"]


def test_frame_bench_named_checkpoint_missing(tmp_path):
    from pipeline.frame_bench import run

    with pytest.raises(UserError, match="--pose-checkpoint"):
        run(data=tmp_path, pose_checkpoint=tmp_path / "none.pt")
