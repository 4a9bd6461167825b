"""The label-free data path: the simulator's unordered per-view 2D detections, a reader that never
reads labels, and the proof that a target with its label files and columns deleted adapts to
identical weights."""
import hashlib
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.adapt.data import TargetDataConfig, detector_boxes, target_samples
from pipeline.adapt.loop import AdaptConfig, adapt
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import synthetic_sample
from pipeline.pose.train import AugmentConfig, TrainConfig, fit
from pipeline.pose.volume import CubeConfig
from sim.dataset import DatasetError, SimDataset
from tests.simdata import tiny_config


@pytest.fixture(scope="module")
def target_dir(tmp_path_factory):
    from sim.generate import generate_dataset

    out = tmp_path_factory.mktemp("adapt_target") / "target"
    # 3 people, false positives in every view on average, no images (not needed here)
    return generate_dataset(tiny_config("render=none", "rig.num_people=3", "labels.det2d_false_positive_rate=1.0"),
                            out=out)


def strip_labels(src, dst):
    """A copy of a dataset holding only what a real unlabelled capture holds."""
    shutil.copytree(src, dst)
    for shard in sorted(dst.glob("shard-*")):
        (shard / "persons.parquet").unlink()
        (shard / "views.parquet").unlink()
        for name, drop in (("points", ["person", "part"]), ("frames", ["num_people"])):
            t = pq.read_table(shard / f"{name}.parquet")
            pq.write_table(t.drop(drop), shard / f"{name}.parquet")
    return dst


def test_detection_lists_hold_every_seen_person_view_without_ids(target_dir):
    ds = SimDataset(target_dir)
    schema = pq.read_schema(target_dir / "shard-00000" / "detections.parquet")
    assert "person" not in schema.names
    fps = 0
    for i in range(len(ds)):
        lab, free = ds.frame(i, labels=True), ds.frame(i, labels=False)
        assert free.det2d is None and free.person_ids is None and free.joints15 is None
        for v in range(ds.num_views):
            listed = [tuple(np.nan_to_num(d, nan=-1).ravel()) for d in free.detections[v]]
            seen = [tuple(np.nan_to_num(lab.det2d[p, v], nan=-1).ravel()) for p in range(len(lab.person_ids))
                    if (lab.det2d[p, v, :, 2] > 0).sum() >= 4]
            for s in seen:                  # every detected person-view is in the list, unchanged
                assert s in listed
            fps += len(listed) - len(seen)
    assert fps > 0                          # and false positives were added


def test_stripped_copy_reads_alike_and_labels_are_refused(target_dir, tmp_path):
    bare = strip_labels(target_dir, tmp_path / "bare")
    a, b = SimDataset(target_dir), SimDataset(bare)
    for i in range(len(a)):
        fa, fb = a.frame(i, labels=False), b.frame(i, labels=False)
        np.testing.assert_array_equal(fa.points, fb.points)
        for da, db in zip(fa.detections, fb.detections):
            np.testing.assert_array_equal(da, db)
    with pytest.raises(DatasetError, match=r"bare/shard-00000/\w+\.parquet"):  # one line naming the file
        b.frame(0, labels=True)
    with pytest.raises(DatasetError, match="labels=False"):
        next(a.persons(labels=False))


def digest(est) -> str:
    h = hashlib.sha256()
    for k, v in sorted(est.state_dict().items()):
        h.update(k.encode())
        h.update(v.numpy().tobytes())
    return h.hexdigest()


def test_target_without_labels_adapts_to_identical_weights(target_dir, tmp_path):
    from pipeline.detect import ClusterDetector, DetectorConfig

    cube, model = CubeConfig(grid=16), PoseModelConfig(width=4)
    pre = tmp_path / "pre.pt"
    fit([synthetic_sample(1, i, n_points=80) for i in range(4)], pre, model, cube,
        TrainConfig(epochs=1, batch_size=2, progress=False), AugmentConfig())
    boxes = detector_boxes(ClusterDetector(DetectorConfig()))
    cfg = AdaptConfig(epochs=1, batch_size=2, lr=1e-3, progress=False)
    results = []
    for name, root in (("full", target_dir), ("bare", strip_labels(target_dir, tmp_path / "bare"))):
        samples, counts = target_samples(SimDataset(root), boxes, TargetDataConfig())
        assert counts["used"] >= 4 and all(s.joints15 is None for s in samples)
        est, _ = adapt(samples, pre, tmp_path / f"{name}.pt", cfg)
        results.append((counts, digest(est)))
    assert results[0] == results[1]
