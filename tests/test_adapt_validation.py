"""Label-free selection of the adapted weights by held-out views (pipeline.adapt.validation and
AdaptConfig.select in pipeline.adapt.loop)."""
import dataclasses

import numpy as np
import pytest

import pipeline.adapt.loop as loop
from pipeline.adapt.loop import AdaptConfig, adapt
from pipeline.adapt.validation import HELDOUT_MIN_KEYPOINTS, heldout_error, hold_out_views
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.samples import synthetic_sample
from pipeline.pose.train import TrainConfig, AugmentConfig, fit, load_checkpoint, load_estimator
from pipeline.pose.volume import CubeConfig
from tests.test_adapt_loop import digest

CFG = dict(epochs=3, batch_size=2, lr=1e-3, progress=False, lr_schedule="constant")


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    path = tmp_path_factory.mktemp("validation") / "pretrained.pt"
    samples = [synthetic_sample(1, i, n_points=80) for i in range(6)]
    fit(samples, path, PoseModelConfig(width=4), CubeConfig(grid=16),
        TrainConfig(epochs=1, batch_size=3, progress=False), AugmentConfig())
    return path


def target(n=8):
    return [dataclasses.replace(synthetic_sample(2, i, n_views=3, n_points=60, noise_px=3.0), joints15=None)
            for i in range(n)]


def persons(n=40, n_views=3):
    return [synthetic_sample(5, i, n_views=n_views, n_points=20, noise_px=0.0) for i in range(n)]


def test_hold_out_views_removes_one_usable_view_from_a_seeded_fraction():
    samples = persons()
    out, held = hold_out_views(samples, 0.5, seed=0)
    assert 10 <= len(held) <= 30 and len(out) == len(samples)
    held_at = {h.index: h for h in held}
    for i, (s, o) in enumerate(zip(samples, out)):
        if i not in held_at:
            assert o is s
            continue
        h = held_at[i]
        # the removed view: gone from the cameras and the detections, kept as the held-out view
        assert len(o.cameras) == len(s.cameras) - 1 and o.det2d.shape[0] == s.det2d.shape[0] - 1
        v = [c.name for c in s.cameras].index(h.camera.name)
        assert h.camera.name not in [c.name for c in o.cameras]
        np.testing.assert_array_equal(h.det2d, s.det2d[v])
        assert (h.det2d[:, 2] > 0).sum() >= HELDOUT_MIN_KEYPOINTS
    # the same persons in another set (or order) hold out the same views: seeded per person
    sub, held_sub = hold_out_views(samples[::-1][:20], 0.5, seed=0)
    names = {(samples[h.index].frame_index, h.camera.name) for h in held}
    assert {(sub[h.index].frame_index, h.camera.name) for h in held_sub} <= names
    assert hold_out_views(samples, 0.0, seed=0)[1] == []
    # a person seen in one view keeps it
    single = persons(10, n_views=1)
    assert hold_out_views(single, 0.99, seed=0)[1] == []


def test_heldout_error_sees_depth_that_the_kept_views_cannot():
    s = synthetic_sample(5, 0, n_views=3, n_points=20, noise_px=0.0)
    out, held = hold_out_views([s], 0.999, seed=0)
    (h,) = held
    truth = s.joints15[None]
    assert heldout_error(truth, held, cap=1.0) == pytest.approx(0.0, abs=1e-9)
    # move every joint along the ray of a kept view: that view sees no change, the held-out one does
    kept = out[0].cameras[0]
    ray = truth[0] + kept.R.T @ kept.t          # X - centre, the centre -R^T t
    moved = truth + 0.3 * ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    uv0, _ = kept.project(truth[0])
    uv1, _ = kept.project(moved[0])
    np.testing.assert_allclose(uv0, uv1, atol=1e-6)
    assert heldout_error(moved, held, cap=1.0) > 0.01
    # the cap bounds each joint's distance
    sideways = truth + 20.0 * h.camera.R[0]      # along the held-out camera's x axis, same depth
    assert heldout_error(sideways, held, cap=0.03) == pytest.approx(0.03)
    assert heldout_error(truth, [], cap=0.03) is None


def test_selection_keeps_the_epoch_with_the_lowest_heldout_error(pretrained, tmp_path):
    snaps = []
    est, hist = adapt(target(), pretrained, tmp_path / "a.pt", AdaptConfig(**CFG, heldout_fraction=0.5, mix_alphas=[]),
                      on_epoch_end=lambda e, m, bank: snaps.append(digest(m.state_dict())) or {})
    errors = [hist[0]["heldout_2d_pretrained"]] + [h["heldout_2d"] for h in hist]
    assert hist[0]["heldout_views"] > 0 and all(e is not None for e in errors)
    k = int(np.argmin(errors)) - 1   # -1: the pretrained weights
    assert hist[-1]["selected_epoch"] == k and load_checkpoint(tmp_path / "a.pt")["selected_epoch"] == k
    want = digest(load_estimator(pretrained).state_dict()) if k < 0 else snaps[k]
    assert digest(est.state_dict()) == digest(load_estimator(tmp_path / "a.pt").state_dict()) == want
    # select last: the same training, the last epoch's weights
    last, hist_last = adapt(target(), pretrained, tmp_path / "b.pt",
                            AdaptConfig(**CFG, heldout_fraction=0.5, select="last"))
    assert digest(last.state_dict()) == snaps[-1] and hist_last[-1]["selected_epoch"] == 2
    assert [h["heldout_2d"] for h in hist_last] == [h["heldout_2d"] for h in hist]


def test_a_mix_of_the_pretrained_and_last_weights_is_kept_when_it_predicts_the_heldout_views_best(
        pretrained, tmp_path, monkeypatch, capsys):
    # held-out errors in the order adapt() asks: pretrained, epochs 1-3, then the mixes 0.25, 0.5, 0.75
    errors = [0.05, 0.04, 0.045, 0.03, 0.029, 0.02, 0.025]
    calls = iter(errors)
    monkeypatch.setattr(loop, "heldout_error", lambda joints, held, cap: next(calls))
    states = []
    est, hist = adapt(target(), pretrained, tmp_path / "a.pt", AdaptConfig(**CFG),
                      on_epoch_end=lambda e, m, bank: states.append({k: v.clone() for k, v in m.state_dict().items()}))
    assert hist[-1]["mix_heldout_2d"] == {"0.25": 0.029, "0.5": 0.02, "0.75": 0.025}
    assert (hist[-1]["selected_epoch"], hist[-1]["selected_alpha"], hist[-1]["selected_heldout_2d"]) == (2, 0.5, 0.02)
    assert [h["selected_alpha"] for h in hist[:-1]] == [1.0, 1.0]
    want = loop.interpolated_state(load_estimator(pretrained).state_dict(), states[-1], 0.5)
    assert digest(est.state_dict()) == digest(want) == digest(load_estimator(tmp_path / "a.pt").state_dict())
    ck = load_checkpoint(tmp_path / "a.pt")
    assert (ck["selected_epoch"], ck["selected_alpha"]) == (2, 0.5) and digest(ck["last_model"]) == digest(states[-1])
    assert ck["epoch_selection"]["epoch"] == 2 and digest(ck["epoch_selection"]["state"]) == digest(states[-1])
    assert "kept the pretrained and epoch 3's weights averaged (0.5 / 0.5)" in capsys.readouterr().err
    # the finished run resumed: nothing trained or scored again, the same weights
    again, hist_again = adapt(target(), pretrained, tmp_path / "a.pt", AdaptConfig(**CFG))
    assert digest(again.state_dict()) == digest(want) and hist_again == hist
    # a mix that is not better than the epochs' choice is not kept; [] scores none
    calls = iter([0.05, 0.04, 0.045, 0.03, 0.03, 0.031, 0.035])
    est, hist = adapt(target(), pretrained, tmp_path / "b.pt", AdaptConfig(**CFG))
    assert (hist[-1]["selected_epoch"], hist[-1]["selected_alpha"]) == (2, 1.0)
    assert digest(est.state_dict()) == digest(states[-1]) and "last_model" not in load_checkpoint(tmp_path / "b.pt")
    calls = iter([0.05, 0.04, 0.045, 0.03])
    _, hist = adapt(target(), pretrained, tmp_path / "c.pt", AdaptConfig(**CFG, mix_alphas=[]))
    assert "mix_heldout_2d" not in hist[-1]


def test_more_epochs_after_a_mix_was_kept_go_on_from_the_epochs_choice(pretrained, tmp_path, monkeypatch):
    real = loop._select_mix

    def mix_always(est, pre, selected, train, held, cfg, encodings, epoch):   # a mix beats every epoch
        _, mixes = real(est, pre, selected, train, held, cfg, encodings, epoch)
        state = loop.interpolated_state(pre, {k: v.clone() for k, v in est.state_dict().items()}, 0.5)
        return {"epoch": epoch, "alpha": 0.5, "error": -1.0, "state": state}, mixes

    cfg = dict(CFG, heldout_fraction=0.5)
    full, hist = adapt(target(), pretrained, tmp_path / "a.pt", AdaptConfig(**cfg))
    monkeypatch.setattr(loop, "_select_mix", mix_always)
    adapt(target(), pretrained, tmp_path / "b.pt", AdaptConfig(**{**cfg, "epochs": 1}))
    assert load_checkpoint(tmp_path / "b.pt")["selected_alpha"] == 0.5
    monkeypatch.setattr(loop, "_select_mix", real)
    longer, hist_b = adapt(target(), pretrained, tmp_path / "b.pt", AdaptConfig(**cfg))
    assert digest(longer.state_dict()) == digest(full.state_dict())
    assert (tmp_path / "a.pt").read_bytes() == (tmp_path / "b.pt").read_bytes()
    assert [hist_b[-1][k] for k in ("selected_epoch", "selected_alpha", "mix_heldout_2d")] == \
        [hist[-1][k] for k in ("selected_epoch", "selected_alpha", "mix_heldout_2d")]


def test_pretrained_weights_kept_when_no_epoch_predicts_the_heldout_views_better(pretrained, tmp_path,
                                                                                 monkeypatch, capsys):
    calls = iter(range(100))
    monkeypatch.setattr(loop, "heldout_error", lambda joints, held, cap: 0.01 + next(calls))   # rises
    est, hist = adapt(target(), pretrained, tmp_path / "a.pt", AdaptConfig(**CFG))
    assert hist[-1]["selected_epoch"] == -1
    base = digest(load_estimator(pretrained).state_dict())
    assert digest(est.state_dict()) == digest(load_estimator(tmp_path / "a.pt").state_dict()) == base
    assert "kept the pretrained weights" in capsys.readouterr().err
    # the checkpoint keeps the last epoch's weights beside them: a resumed run trains on from there
    ck = load_checkpoint(tmp_path / "a.pt")
    assert digest(ck["last_model"]) != base


def test_resume_keeps_the_selection(pretrained, tmp_path):
    cfg = dict(CFG, heldout_fraction=0.5)
    full, hist = adapt(target(), pretrained, tmp_path / "a.pt", AdaptConfig(**cfg))
    adapt(target(), pretrained, tmp_path / "b.pt", AdaptConfig(**{**cfg, "epochs": 1}))
    resumed, hist_b = adapt(target(), pretrained, tmp_path / "b.pt", AdaptConfig(**cfg))
    assert digest(resumed.state_dict()) == digest(full.state_dict())
    assert hist_b[-1]["selected_epoch"] == hist[-1]["selected_epoch"]


def test_config_errors():
    with pytest.raises(ValueError, match="heldout_fraction"):
        AdaptConfig(heldout_fraction=1.0)
    with pytest.raises(ValueError, match="select"):
        AdaptConfig(select="best")
    with pytest.raises(ValueError, match="heldout_fraction > 0"):
        AdaptConfig(heldout_fraction=0.0)
    with pytest.raises(ValueError, match="heldout_cap"):
        AdaptConfig(heldout_cap=0.0)
    AdaptConfig(heldout_fraction=0.0, select="last")
    for bad in ([0.5, 0.25], [0.0, 0.5], [1.0], [0.5, 0.5], ["x"]):
        with pytest.raises(ValueError, match="mix_alphas"):
            AdaptConfig(mix_alphas=bad)


def test_no_view_to_hold_out_warns_and_keeps_the_pretrained_weights(pretrained, tmp_path, capsys):
    one_view = [dataclasses.replace(synthetic_sample(2, i, n_views=1, n_points=60), joints15=None)
                for i in range(4)]
    snaps = []
    cfg = {**CFG, "epochs": 1}
    est, hist = adapt(one_view, pretrained, tmp_path / "a.pt", AdaptConfig(**cfg),
                      on_epoch_end=lambda e, m, bank: snaps.append(digest(m.state_dict())) or {})
    assert "cannot be validated" in capsys.readouterr().err
    assert hist[-1]["heldout_2d"] is None and hist[-1]["selected_epoch"] == -1
    assert digest(est.state_dict()) == digest(load_estimator(pretrained).state_dict()) != snaps[-1]
    last, _ = adapt(one_view, pretrained, tmp_path / "b.pt", AdaptConfig(**cfg, select="last"))
    assert digest(last.state_dict()) == snaps[-1]
