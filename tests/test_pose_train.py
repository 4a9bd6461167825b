import os

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp

from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import synthetic_sample
from pipeline.pose.train import (AugmentConfig, TrainConfig, augment, fit, fit_many, l1_joint_loss, load_checkpoint,
                                 load_estimator, rotate_sample_z, train)
from pipeline.pose.volume import CubeConfig

CUBE = CubeConfig(grid=8)
MODEL = PoseModelConfig(name="fast", width=4)


def _samples(n=8):
    return [synthetic_sample(seed=5, index=i, n_points=80) for i in range(n)]


def _cfg(epochs):
    return TrainConfig(epochs=epochs, batch_size=4, seed=1, progress=False)


def test_rotation_about_z_keeps_projections_of_points_and_joints():
    s = _samples(1)[0]
    r = rotate_sample_z(s, 0.9)
    assert not np.allclose(r.joints15, s.joints15)
    for c0, c1 in zip(s.cameras, r.cameras):
        assert np.allclose(c0.project(s.joints15)[0], c1.project(r.joints15)[0], atol=1e-6)
        assert np.allclose(c0.project(s.points)[0], c1.project(r.points)[0], atol=1e-6)
        assert np.allclose(c1.R @ c1.R.T, np.eye(3), atol=1e-9)
    # heights are unchanged by a rotation about the vertical axis
    assert np.allclose(r.joints15[:, 2], s.joints15[:, 2])


def test_augment_is_seeded_and_keeps_a_view():
    s = _samples(1)[0]
    cfg = AugmentConfig(view_drop=1.0, no_camera=0.0)
    a = augment(s, cfg, np.random.default_rng(3))
    b = augment(s, cfg, np.random.default_rng(3))
    assert np.array_equal(a.points, b.points) and np.array_equal(a.det2d, b.det2d, equal_nan=True)
    has_det = (np.nan_to_num(a.det2d[..., 2]) > 0).any(axis=1)
    assert has_det.sum() == 1          # every view dropped but one
    assert len(a.points) <= len(s.points)


def test_augment_can_remove_a_whole_modality_but_never_both():
    s = _samples(1)[0]
    only_cam = augment(s, AugmentConfig(no_lidar=1.0, no_camera=0.0), np.random.default_rng(0))
    assert len(only_cam.points) == 0 and (only_cam.det2d[..., 2] > 0).any()
    only_lidar = augment(s, AugmentConfig(no_lidar=0.0, no_camera=1.0), np.random.default_rng(0))
    assert len(only_lidar.points) > 0 and not (np.nan_to_num(only_lidar.det2d[..., 2]) > 0).any()
    with pytest.raises(ValueError, match="no_lidar"):
        AugmentConfig(no_lidar=1.5)


def test_l1_loss_masks_missing_joints():
    pred = torch.zeros(1, 2, 3)
    target = torch.tensor([[[0.1, 0.1, 0.1], [float("nan"), 5.0, 5.0]]])
    assert l1_joint_loss(pred, target).item() == pytest.approx((0.3 + 10.0) / 5)


def test_training_reduces_loss_and_checkpoint_loads_weights_only(tmp_path):
    path = tmp_path / "fused.pt"
    hist = train(_samples(12), path, MODEL, CUBE, _cfg(3), AugmentConfig(enabled=False))
    assert len(hist) == 3 and hist[-1] < hist[0]
    ck = torch.load(path, weights_only=True)
    assert ck["epoch"] == 2 and ck["model_cfg"]["name"] == "fast"
    est = load_estimator(path)
    assert not est.training and est.cube_cfg.grid == 8
    assert not any(p.name.endswith(".tmp") or ".tmp" in p.name for p in tmp_path.iterdir())


def test_resume_after_interruption_matches_uninterrupted_run(tmp_path):
    full = tmp_path / "full.pt"
    train(_samples(), full, MODEL, CUBE, _cfg(2), AugmentConfig())
    part = tmp_path / "part.pt"

    class Interrupted(Exception):
        pass

    def stop(epoch, estimators):
        raise Interrupted  # killed right after epoch 1's checkpoint was written

    with pytest.raises(Interrupted):
        fit_many(_samples(), {"model": (MODEL, part)}, CUBE, _cfg(2), AugmentConfig(), on_epoch_end=stop)
    assert load_checkpoint(part)["epoch"] == 0
    hist = train(_samples(), part, MODEL, CUBE, _cfg(2), AugmentConfig())  # resumes at epoch 2
    a, b = load_checkpoint(full), load_checkpoint(part)
    assert len(hist) == 2 and hist == a["history"]
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    # and the same bytes (DVC hashes the file): history read back pickles as a fresh run's
    assert full.read_bytes() == part.read_bytes()


def test_resume_refuses_a_checkpoint_of_another_config(tmp_path):
    path = tmp_path / "x.pt"
    train(_samples(4), path, MODEL, CUBE, _cfg(1), AugmentConfig(enabled=False))
    with pytest.raises(ValueError, match="x.pt: checkpoint has model.width = 4, the config says 8"):
        train(_samples(4), path, PoseModelConfig(name="fast", width=8), CUBE, _cfg(2))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="bad.pt"):
        load_checkpoint(tmp_path / "bad.pt")


def test_resume_refuses_other_training_settings_or_data(tmp_path):
    """A finished or interrupted run is resumed only by the same training: another seed, learning
    rate, schedule length, augmentation or training set is refused, naming the setting, instead of
    silently continuing (or returning) the other run's weights."""
    import dataclasses
    import warnings

    path = tmp_path / "x.pt"
    train(_samples(4), path, MODEL, CUBE, _cfg(1), AugmentConfig(enabled=False))
    first = path.read_bytes()
    cases = [(_samples(4), dataclasses.replace(_cfg(1), seed=2), AugmentConfig(enabled=False), "train.seed = 1"),
             (_samples(4), dataclasses.replace(_cfg(1), lr=5e-4), AugmentConfig(enabled=False), "train.lr"),
             (_samples(4), _cfg(3), AugmentConfig(enabled=False), "train.epochs = 1, this run has 3"),
             (_samples(4), _cfg(1), AugmentConfig(), "augment.enabled = False"),
             (_samples(5), _cfg(1), AugmentConfig(enabled=False), r"other training samples \(4, this run 5\)"),
             (_samples(4)[::-1], _cfg(1), AugmentConfig(enabled=False), "same count, other content"),
             (_samples(4), dataclasses.replace(_cfg(1), lr_schedule="constant"), AugmentConfig(enabled=False),
              "train.lr_schedule = 'cosine', this run has 'constant'")]
    for samples, cfg, aug, message in cases:
        with pytest.raises(ValueError, match=message):
            train(samples, path, MODEL, CUBE, cfg, aug)
    assert path.read_bytes() == first                      # nothing was trained or written
    # the same run again returns the finished checkpoint untouched; progress bars change nothing
    train(_samples(4), path, MODEL, CUBE, dataclasses.replace(_cfg(1), progress=True), AugmentConfig(enabled=False))
    assert path.read_bytes() == first
    # under a constant learning rate a finished run may be trained further
    const = dataclasses.replace(_cfg(1), lr_schedule="constant")
    train(_samples(4), tmp_path / "c.pt", MODEL, CUBE, const, AugmentConfig(enabled=False))
    hist = train(_samples(4), tmp_path / "c.pt", MODEL, CUBE, dataclasses.replace(const, epochs=2),
                 AugmentConfig(enabled=False))
    assert len(hist) == 2
    # a loss is part of the training: another one, or the same with other arguments, is refused
    import functools

    from pipeline.pose.train import fit, supervised_l1

    def weighted(batch, output, w=1.0):
        loss, logs = supervised_l1(batch, output)
        return w * loss, logs

    fit(_samples(4), tmp_path / "w.pt", MODEL, CUBE, _cfg(1), AugmentConfig(enabled=False),
        loss_fn=functools.partial(weighted, w=1.0))
    with pytest.raises(ValueError, match="other loss"):
        fit(_samples(4), tmp_path / "w.pt", MODEL, CUBE, _cfg(1), AugmentConfig(enabled=False),
            loss_fn=functools.partial(weighted, w=5.0))
    # a checkpoint of an older version (no recorded settings) resumes, with a warning naming it
    ck = load_checkpoint(path)
    del ck["training"]
    torch.save(ck, tmp_path / "old.pt")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train(_samples(4), tmp_path / "old.pt", MODEL, CUBE, _cfg(1), AugmentConfig(enabled=False))
    assert any("old.pt: checkpoint does not record its training settings" in str(w.message) for w in caught)


def _ddp_worker(rank, world_size, init_file, out_dir):
    import torch.distributed as dist

    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world_size)
    try:
        est, _ = fit(_samples(8), os.path.join(out_dir, f"ddp{rank}.pt"), MODEL, CUBE, _cfg(2),
                     AugmentConfig(), rank=rank, world_size=world_size)
        torch.save(est.state_dict(), os.path.join(out_dir, f"weights{rank}.pt"))
    finally:
        dist.destroy_process_group()


def test_ddp_two_cpu_processes_end_with_identical_weights(tmp_path):
    mp.spawn(_ddp_worker, args=(2, str(tmp_path / "init"), str(tmp_path)), nprocs=2, join=True)
    w0 = torch.load(tmp_path / "weights0.pt", weights_only=True)
    w1 = torch.load(tmp_path / "weights1.pt", weights_only=True)
    assert w0.keys() == w1.keys()
    for k in w0:
        assert torch.equal(w0[k], w1[k]), k
    ck = load_checkpoint(tmp_path / "ddp0.pt")
    assert ck["epoch"] == 1 and not (tmp_path / "ddp1.pt").exists()   # only rank 0 writes
    # and training moved the weights (a DDP run that silently did nothing would also agree)
    torch.manual_seed(1)
    from pipeline.pose.estimator import PoseEstimator
    fresh = PoseEstimator(MODEL, CUBE).state_dict()
    assert any(not torch.equal(fresh[k], w0[k]) for k in w0 if w0[k].is_floating_point())


def test_lockstep_training_of_variants_equals_training_each_alone(tmp_path):
    from pipeline.pose.train import fit_many
    cam = PoseModelConfig(name="fast", width=4, modality="camera_only")
    out = fit_many(_samples(), {"fused": (MODEL, tmp_path / "f.pt"), "camera_only": (cam, tmp_path / "c.pt")},
                   CUBE, _cfg(1), AugmentConfig())
    for cfg, key in ((cam, "camera_only"),):   # the variant whose unused input differs
        alone, hist = fit(_samples(), tmp_path / f"alone_{key}.pt", cfg, CUBE, _cfg(1), AugmentConfig())
        a, b = alone.state_dict(), out[key][0].state_dict()
        assert hist == out[key][1]
        for k in a:
            assert torch.equal(a[k], b[k]), (key, k)


def test_cosine_learning_rate_schedule():
    from pipeline.pose.train import TrainConfig

    cfg = TrainConfig(lr=1e-3, lr_schedule="cosine", lr_min_factor=0.1)
    lrs = [cfg.lr_at(p) for p in np.linspace(0, 1, 11)]
    assert lrs[0] == pytest.approx(1e-3) and lrs[-1] == pytest.approx(1e-4)
    assert lrs[5] == pytest.approx(0.55e-3) and all(a >= b for a, b in zip(lrs, lrs[1:]))
    assert TrainConfig(lr=2e-3, lr_schedule="constant").lr_at(0.7) == 2e-3
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(lr_schedule="step")
    with pytest.raises(ValueError, match="lr_min_factor"):
        TrainConfig(lr_min_factor=2.0)


# --- the open loop: init checkpoint, pluggable loss, what batches carry -------------------------
def test_custom_loss_sees_cameras_detections_ids_and_entropy(tmp_path):
    samples = [synthetic_sample(seed=5, index=i, n_points=80, noise_px=0.0) for i in range(6)]
    seen = []

    def loss_fn(batch, output):
        joints, entropy = output["joints"], output["entropy"]
        assert joints.shape == (len(joints), 15, 3) and entropy.shape == (len(joints), 15)
        assert (entropy >= 0).all() and (entropy <= 3 * np.log(CUBE.grid) + 1e-4).all()
        # the batch's cameras see the batch's (augmented) world: targets project onto the
        # unchanged 2D detections (det noise off), and the original labels map into that world
        uv, _ = batch["cameras"].project(batch["target"].double())
        det = batch["det2d"].double()
        ok = det[..., 2] > 0
        assert ok.any() and torch.allclose(uv[ok], det[..., :2][ok], atol=1e-3)
        orig = torch.tensor(np.stack([samples[i].joints15 for i in batch["sample_id"].tolist()]))
        R, c = batch["world_rotation"], batch["world_pivot"][:, None]
        assert torch.allclose((orig - c) @ R.transpose(1, 2) + c, batch["target"].double(), atol=1e-5)
        seen.extend(batch["sample_id"].tolist())
        loss = l1_joint_loss(joints, batch["target"])
        return loss, {"mean_entropy": entropy.mean().detach()}

    aug = AugmentConfig(det_noise_px=0.0, center_jitter=0.0)
    fit(samples, tmp_path / "m.pt", MODEL, CUBE, _cfg(2), aug, loss_fn=loss_fn)
    assert sorted(seen) == sorted(list(range(6)) * 2)     # sample ids index `samples`, each once an epoch
    logs = load_checkpoint(tmp_path / "m.pt")["logs"]
    assert len(logs) == 2 and logs[0]["mean_entropy"] > 0


def test_training_starts_from_a_checkpoint_and_refuses_another_grid_or_variant(tmp_path):
    from sim.errors import UserError

    base = tmp_path / "base.pt"
    train(_samples(4), base, MODEL, CUBE, _cfg(1), AugmentConfig(enabled=False))
    start = load_checkpoint(base)["model"]

    def zero_loss(batch, output):   # zero gradients: Adam leaves the weights where they start
        return output["joints"].sum() * 0.0, {}

    est, _ = fit(_samples(4), tmp_path / "tuned.pt", MODEL, CUBE, _cfg(1), AugmentConfig(enabled=False),
                 init=base, loss_fn=zero_loss)
    for name, p in est.named_parameters():
        assert torch.equal(p.detach(), start[name]), name
    with pytest.raises(UserError, match=r"base\.pt.*grid"):
        fit(_samples(4), tmp_path / "g.pt", MODEL, CubeConfig(grid=12), _cfg(1), init=base)
    with pytest.raises(UserError, match=r"base\.pt.*modality"):
        fit(_samples(4), tmp_path / "v.pt", PoseModelConfig(name="fast", width=4, modality="camera_only"),
            CUBE, _cfg(1), init=base)


_FRESH = """
import sys, torch
torch.set_num_threads(1)
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import synthetic_sample
from pipeline.pose.train import AugmentConfig, TrainConfig, train
from pipeline.pose.volume import CubeConfig
samples = [synthetic_sample(seed=5, index=i, n_points=80) for i in range(8)]
hist = train(samples, sys.argv[1], PoseModelConfig(name="fast", width=4), CubeConfig(grid=8),
             TrainConfig(epochs=2, batch_size=4, seed=1, progress=False), AugmentConfig())
print(repr(hist))
"""


def test_two_fresh_processes_train_identical_checkpoints(tmp_path):
    import subprocess
    import sys

    outs = []
    for k in range(2):
        path = tmp_path / f"run{k}.pt"
        res = subprocess.run([sys.executable, "-c", _FRESH, str(path)], capture_output=True, text=True,
                             timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        outs.append((res.stdout.strip().splitlines()[-1], load_checkpoint(path)))
    assert outs[0][0] == outs[1][0]                       # same losses, printed in full precision
    a, b = outs[0][1]["model"], outs[1][1]["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
