"""The adaptation loop (pipeline.adapt.loop): pseudo-label bank, resume, determinism across
processes, labels never read, bad input."""
import dataclasses
import hashlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pipeline.adapt.loop import AdaptConfig, adapt
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import synthetic_sample
from pipeline.pose.train import AugmentConfig, TrainConfig, fit, load_checkpoint, load_estimator
from pipeline.pose.volume import CubeConfig
from sim.errors import UserError

CUBE = CubeConfig(grid=16)
MODEL = PoseModelConfig(width=4)


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    path = tmp_path_factory.mktemp("adapt") / "pretrained.pt"
    samples = [synthetic_sample(1, i, n_points=80) for i in range(6)]
    fit(samples, path, MODEL, CUBE, TrainConfig(epochs=1, batch_size=3, progress=False), AugmentConfig())
    return path


def target(n=5, labels=False):
    out = [synthetic_sample(2, i, n_views=3, n_points=60, noise_px=3.0) for i in range(n)]
    return out if labels else [dataclasses.replace(s, joints15=None) for s in out]


def digest(state: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(state):
        h.update(k.encode())
        h.update(state[k].detach().cpu().numpy().tobytes())
    return h.hexdigest()


# constant lr: these tests also add epochs to a finished run (a cosine schedule spans the run's
# epochs, so it refuses that; test_cosine_schedule_decays_and_resumes_mid_run)
CFG = dict(epochs=2, batch_size=2, lr=1e-3, progress=False, lr_schedule="constant")


def test_adapt_writes_checkpoint_bank_and_history(pretrained, tmp_path):
    out = tmp_path / "adapted.pt"
    seen = []
    est, hist = adapt(target(), pretrained, out, AdaptConfig(**CFG),
                      on_epoch_end=lambda e, est, bank: seen.append(e) or {"probe": e * 10})
    assert seen == [0, 1] and [h["epoch"] for h in hist] == [0, 1] and hist[1]["probe"] == 10
    for h in hist:
        assert set(h) >= {"l2d", "l3d", "lprior", "total", "kept_pseudo_labels", "mean_max_entropy"}
        assert h["persons"] == 5 and 0 <= h["kept_pseudo_labels"] <= 5
    ck = load_checkpoint(out)
    assert ck["epoch"] == 1 and ck["bank_joints"].shape == (5, 15, 3) and ck["bank_entropy"].shape == (5,)
    # the adapted checkpoint is a pose checkpoint the evaluation reads, with changed weights
    adapted, base = load_estimator(out), load_estimator(pretrained)
    assert digest(adapted.state_dict()) == digest(est.state_dict())
    assert digest(adapted.state_dict()) != digest(base.state_dict())


def test_resume_equals_uninterrupted(pretrained, tmp_path):
    full, _ = adapt(target(), pretrained, tmp_path / "a.pt", AdaptConfig(**CFG))
    adapt(target(), pretrained, tmp_path / "b.pt", AdaptConfig(**{**CFG, "epochs": 1}))
    resumed, hist = adapt(target(), pretrained, tmp_path / "b.pt", AdaptConfig(**CFG))
    assert len(hist) == 2
    assert digest(resumed.state_dict()) == digest(full.state_dict())
    assert (tmp_path / "a.pt").read_bytes() == (tmp_path / "b.pt").read_bytes()  # DVC hashes bytes
    # a finished run resumes to itself without training
    again, _ = adapt(target(), pretrained, tmp_path / "b.pt", AdaptConfig(**CFG))
    assert digest(again.state_dict()) == digest(full.state_dict())


def test_labels_are_never_read(pretrained, tmp_path):
    """Targets with true 3D labels, with none, and with garbage in their place adapt to the same
    weights: the loop cannot see joints15."""
    plain, _ = adapt(target(), pretrained, tmp_path / "none.pt", AdaptConfig(**CFG))
    labelled, _ = adapt(target(labels=True), pretrained, tmp_path / "true.pt", AdaptConfig(**CFG))
    garbage = [dataclasses.replace(s, joints15=np.full((15, 3), 1e6)) for s in target()]
    junk, _ = adapt(garbage, pretrained, tmp_path / "junk.pt", AdaptConfig(**CFG))
    assert digest(plain.state_dict()) == digest(labelled.state_dict()) == digest(junk.state_dict())


def test_ablation_terms_differ(pretrained, tmp_path):
    a, ha = adapt(target(), pretrained, tmp_path / "2d.pt", AdaptConfig(**CFG, terms=["2d"]))
    b, hb = adapt(target(), pretrained, tmp_path / "all.pt", AdaptConfig(**CFG))
    assert "l3d" not in ha[0] and "lprior" not in ha[0]
    assert digest(a.state_dict()) != digest(b.state_dict())


def test_deterministic_in_two_fresh_processes(pretrained, tmp_path):
    script = textwrap.dedent(f"""
        import dataclasses, hashlib, torch
        from pipeline.adapt.loop import AdaptConfig, adapt
        from pipeline.pose.samples import synthetic_sample
        torch.set_num_threads(1)
        s = [dataclasses.replace(synthetic_sample(2, i, n_views=3, n_points=60, noise_px=3.0), joints15=None)
             for i in range(5)]
        est, _ = adapt(s, {str(pretrained)!r}, __import__("sys").argv[1], AdaptConfig(**{CFG!r}))
        h = hashlib.sha256()
        for k, v in sorted(est.state_dict().items()):
            h.update(k.encode()); h.update(v.numpy().tobytes())
        print(h.hexdigest())
    """)
    outs = [subprocess.run([sys.executable, "-c", script, str(tmp_path / f"p{i}.pt")], capture_output=True,
                           text=True, check=True).stdout.strip() for i in range(2)]
    assert len(outs[0]) == 64 and outs[0] == outs[1]


def test_bad_input(pretrained, tmp_path):
    with pytest.raises(ValueError, match="empty"):
        adapt([], pretrained, tmp_path / "x.pt", AdaptConfig(**CFG))
    with pytest.raises(ValueError, match="not found"):
        adapt(target(), tmp_path / "missing.pt", tmp_path / "x.pt", AdaptConfig(**CFG))
    adapt(target(), pretrained, tmp_path / "y.pt", AdaptConfig(**{**CFG, "epochs": 1}))
    # an output of another run is refused as a UserError (one line from the stage CLI, found when
    # adapting the same networks to a second target rig without deleting the first one's output)
    with pytest.raises(UserError, match=r"another config is there \(pose\.adapt\.lr = 0\.\d+, this run 0\.5;.*delete it"):
        adapt(target(), pretrained, tmp_path / "y.pt", AdaptConfig(**{**CFG, "lr": 0.5}))
    with pytest.raises(UserError, match="another set of target persons.*delete it"):
        adapt(target(4), pretrained, tmp_path / "y.pt", AdaptConfig(**CFG))
    with pytest.raises(ValueError, match="terms"):
        AdaptConfig(terms=["2d", "depth"])


def test_random_views_move_the_pseudo_label_with_the_cameras():
    """An augmented view's pseudo-label projects to the same pixels in the re-posed cameras as the
    original label in the original ones, so the 2D and 3D terms stay consistent."""
    from pipeline.adapt.loop import _random_views

    batch = target(3, labels=True)
    labels = np.stack([s.joints15 for s in batch])
    views, moved = _random_views(batch, labels, CUBE, seed=0, epoch=1, idx=[0, 1, 2])
    assert not np.allclose(moved, labels)
    for s, v, a, b in zip(batch, views, labels, moved):
        for cam0, cam1 in zip(s.cameras, v.cameras):
            assert np.allclose(cam0.project(a)[0], cam1.project(b)[0], atol=1e-6)
    again, moved2 = _random_views(batch, labels, CUBE, seed=0, epoch=1, idx=[0, 1, 2])
    assert np.array_equal(moved, moved2)   # seeded per (epoch, sample)


def test_plain_views_are_the_facing_frame_under_facing():
    """augment off: world axes give the samples unchanged; under cube.orient facing each person is
    still turned to its facing (the frame the network was trained in), its label moved with it."""
    import dataclasses as dc

    from pipeline.adapt.loop import _random_views
    from pipeline.pose.orient import facing_yaw

    batch = target(3, labels=True)
    labels = np.stack([s.joints15 for s in batch])
    views, same = _random_views(batch, labels, CUBE, seed=0, epoch=1, idx=[0, 1, 2], random=False)
    assert all(v is s for v, s in zip(views, batch)) and np.array_equal(same, labels)
    facing = dc.replace(CUBE, orient="facing")
    views, moved = _random_views(batch, labels, facing, seed=0, epoch=1, idx=[0, 1, 2], random=False)
    for s, v, a, b in zip(batch, views, labels, moved):
        if np.isfinite(facing_yaw(s.cameras, s.det2d, origin=s.center)):
            assert abs(facing_yaw(v.cameras, v.det2d, origin=v.center)) < 1e-6
        for cam0, cam1 in zip(s.cameras, v.cameras):
            assert np.allclose(cam0.project(a)[0], cam1.project(b)[0], atol=1e-6)


def test_augment_changes_the_run_and_resumes(pretrained, tmp_path):
    plain, _ = adapt(target(), pretrained, tmp_path / "plain.pt", AdaptConfig(**CFG, augment=False))
    cfg = AdaptConfig(**CFG, augment=True)
    full, hist = adapt(target(), pretrained, tmp_path / "aug.pt", cfg)
    assert digest(full.state_dict()) != digest(plain.state_dict())
    adapt(target(), pretrained, tmp_path / "aug2.pt", dataclasses.replace(cfg, epochs=1))
    resumed, _ = adapt(target(), pretrained, tmp_path / "aug2.pt", cfg)
    assert digest(resumed.state_dict()) == digest(full.state_dict())


def test_cosine_schedule_decays_and_resumes_mid_run(pretrained, tmp_path):
    """pose.adapt.lr_schedule cosine: the lr falls per step over the run's epochs (the last step's
    is the schedule's), a run interrupted after an epoch resumes to the uninterrupted weights, and
    a checkpoint of another epoch count (another schedule) is refused."""
    from pipeline.pose.train import load_checkpoint

    cfg = AdaptConfig(**{**CFG, "lr_schedule": "cosine"})
    full, _ = adapt(target(), pretrained, tmp_path / "cos.pt", cfg)
    const, _ = adapt(target(), pretrained, tmp_path / "const.pt", AdaptConfig(**CFG))   # constant
    assert digest(full.state_dict()) != digest(const.state_dict())
    steps = 3   # 5 persons, batches of 2
    last = load_checkpoint(tmp_path / "cos.pt")["optimizer"]["param_groups"][0]["lr"]
    assert last == pytest.approx(cfg.lr_at((1 + (steps - 1) / steps) / 2)) and last < 0.2 * cfg.lr

    class Stop(Exception):
        pass

    def stop_at_second_epoch(epoch, est, bank):
        if epoch == 1:
            raise Stop

    with pytest.raises(Stop):
        adapt(target(), pretrained, tmp_path / "cut.pt", cfg, on_epoch_end=stop_at_second_epoch)
    resumed, hist = adapt(target(), pretrained, tmp_path / "cut.pt", cfg)
    assert len(hist) == 2 and digest(resumed.state_dict()) == digest(full.state_dict())
    with pytest.raises(ValueError, match=r"another config is there \(pose\.adapt\.epochs = 2, this run 3"):
        adapt(target(), pretrained, tmp_path / "cos.pt", dataclasses.replace(cfg, epochs=3))


def test_a_target_seen_in_one_view_only_is_warned_about(pretrained, tmp_path, capsys):
    """One camera: the 2D term cannot fix depth (measured: adaptation made a one-camera rig's fused
    network 17 mm worse), so the loop says so; two views: no warning."""
    from pipeline.adapt.loop import two_views

    one = [synthetic_sample(2, i, n_views=1, n_points=60, noise_px=3.0) for i in range(3)]
    assert not any(two_views(s) for s in one) and all(two_views(s) for s in target(3))
    adapt(one, pretrained, tmp_path / "one.pt", AdaptConfig(**dict(CFG, epochs=1)))
    assert "no target person is seen in two views" in capsys.readouterr().err
    adapt(target(3), pretrained, tmp_path / "three.pt", AdaptConfig(**dict(CFG, epochs=1)))
    assert "two views" not in capsys.readouterr().err


def test_a_target_with_few_views_per_joint_is_warned_about(pretrained, tmp_path, capsys):
    """Under 3 views per detected joint the adaptation made the fused network worse on 6 of 8
    measured rigs (docs/adapt.md, "How many views"): the loop says how many views it has, from the
    2D detections alone; with 5 views it says nothing."""
    from pipeline.adapt.loop import FEW_VIEWS_PER_JOINT, views_per_joint

    pair = [synthetic_sample(2, i, n_views=2, n_points=60, noise_px=3.0) for i in range(3)]
    five = [synthetic_sample(2, i, n_views=5, n_points=60, noise_px=3.0) for i in range(3)]
    assert 1.0 < views_per_joint(pair) <= 2.0 < FEW_VIEWS_PER_JOINT <= views_per_joint(five) <= 5.0
    missed = dataclasses.replace(five[0], det2d=five[0].det2d.copy())
    missed.det2d[2:] = np.nan                       # three views miss every joint: 2 views left
    assert views_per_joint([missed]) <= 2.0 and views_per_joint([]) == 0.0
    adapt(pair, pretrained, tmp_path / "pair.pt", AdaptConfig(**dict(CFG, epochs=1)))
    err = capsys.readouterr().err
    assert f"seen in {views_per_joint(pair):.1f} views on average" in err and "two views" not in err
    adapt(five, pretrained, tmp_path / "five.pt", AdaptConfig(**dict(CFG, epochs=1)))
    assert "warning" not in capsys.readouterr().err
