"""`python -m pipeline.pose2d.fill`: a copy of a dataset with the 2D estimator's detections."""
import json

import numpy as np
import pytest

from sim.dataset import DatasetError, SimDataset
from sim.errors import UserError
from tests.simdata import tiny_config, tiny_dataset  # noqa: F401  (session fixture: a tiny simulated dataset)


class ShiftedLabels:
    """A stand-in estimator: the crop's centre for every joint, so its output is known exactly."""

    def estimate(self, image, crop, keep_fn=None):
        from pipeline.pose2d.estimator import Pose2D

        kp = np.zeros((15, 3))
        kp[:, :2] = crop.center
        kp[:, 2] = 0.8
        return Pose2D(keypoints=kp, flag=0.9, crop=crop)


def test_fill_replaces_det2d_and_detections_and_verifies(tiny_dataset, tmp_path):  # noqa: F811
    from pipeline.pose2d.fill import fill
    from sim.generate import fingerprint_of
    from sim.verify import verify_dataset

    out = fill(tiny_dataset, tmp_path / "filled", ShiftedLabels())
    assert verify_dataset(out) == []
    src, new = SimDataset(tiny_dataset), SimDataset(out, verify=True)
    assert new.meta["config"]["labels"]["det2d_source"] == "estimator"
    assert src.meta["config"]["labels"]["det2d_source"] == "noise_model"
    assert new.meta["fingerprint"] == fingerprint_of(new.meta["config"]) != src.meta["fingerprint"]
    for i in range(len(src)):
        a, b = src.frame(i), new.frame(i)
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.joints2d, b.joints2d)
        seen = b.det2d[..., 2] > 0
        assert seen.any() and not np.array_equal(np.nan_to_num(a.det2d), np.nan_to_num(b.det2d))
        # every joint of a kept person-view sits at one point (the stand-in's crop centre)
        for p, v in zip(*np.nonzero(seen.any(-1))):
            assert np.ptp(b.det2d[p, v][seen[p, v], :2], axis=0).max() < 1e-3
        # the unordered lists: the kept person-views, no false positives
        kept = (b.det2d[..., 2] > 0).sum(-1) >= 4
        assert [len(d) for d in b.detections] == kept.sum(0).tolist()
    assert not list(tmp_path.glob(".filled*"))           # no temporary folder left


def test_fill_refuses_bad_inputs(tiny_dataset, tmp_path):  # noqa: F811
    from pipeline.pose2d.fill import fill

    (tmp_path / "taken").mkdir()
    with pytest.raises(UserError, match="taken: exists"):
        fill(tiny_dataset, tmp_path / "taken", ShiftedLabels())
    with pytest.raises(DatasetError, match="meta.json"):
        fill(tmp_path / "taken", tmp_path / "new", ShiftedLabels())
    assert not (tmp_path / "new").exists()


def test_the_simulator_refuses_det2d_source_estimator():
    with pytest.raises(UserError, match="det2d_source.*pipeline.pose2d.fill"):
        tiny_config("labels.det2d_source=estimator")
