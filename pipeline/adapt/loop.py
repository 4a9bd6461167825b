"""Entropy-guided unsupervised adaptation of a pretrained pose estimator to unlabelled persons.

    from pipeline.adapt.loop import AdaptConfig, adapt
    estimator, history = adapt(samples, "data/pose/fused.pt", "data/adapt/fused.pt", AdaptConfig())

The samples are PersonSamples without 3D labels (`joints15` is never read): points, cube centre,
cameras and the person's 2D detections in every view (from `pipeline.adapt.association`).

Pseudo-label bank. Before the first epoch the pretrained model predicts every person (eval mode,
no augmentation); after every epoch the adapted model predicts them again. Each person's entry is
its joints (K, 3) and its maximum joint entropy; the L3D term of epoch e uses the bank written at
the end of epoch e-1 (the pretrained model's predictions for epoch 0), gated by
max entropy < lambda scaled to the cube's grid (pipeline.adapt.losses.entropy_threshold).
With `augment` (default), each step sees every person in a random view of its cube (rotated about
the vertical, sub-voxel shift) with its pseudo-label moved alike, so the terms never see the same
quantisation of a person twice; measured, the full loss ends 2.2 mm better than in plain views
(docs/adapt.md, the ablation's all_plain_views row).

Selection (`select`, pipeline.adapt.validation). From a seeded `heldout_fraction` of the persons
seen in two or more views one view is removed before anything else (input, loss and bank never
see it); after every refresh of the bank the predictions of those persons are projected into
their removed view and compared with its 2D detections. With select "heldout" (default) the
output weights are those, among the pretrained ones and every epoch's, that predict the held-out
views best; how often that is the right choice, measured over many target rigs, is in
docs/adapt.md ("Held-out views"; pipeline.analysis.heldout_views). Without any view to hold out
(a one-camera rig) nothing says the adaptation helped, and the pretrained weights stay.
After the last epoch, with `mix_alphas`, the pretrained and the last epoch's weights averaged,
(1 - alpha) x pretrained + alpha x last (robust fine-tuning's weight averaging), are scored alike
and kept where one predicts the held-out views better still: measured over the target rigs with
the study's 8 test-time views, the adaptation alone lost to the better of the pretrained and the
last epoch's weights where a mix did not (docs/adapt.md, "The pretrained and the adapted weights
averaged"). The weights kept are (1 - selected_alpha) x pretrained + selected_alpha x the weights
of epoch `selected_epoch` (-1: the pretrained ones; selected_alpha 1: that epoch's as they are).
The training is the same for either `select`.

Determinism and resume: the batch order of epoch e is rng_for(seed, "adapt_shuffle", e); the
weights, optimizer state, bank and history are checkpointed atomically after every epoch, so a
resumed run continues exactly where an uninterrupted one would be (same weights, bit for bit, on
the same machine and thread count); the checkpoint's `model` is the selection so far, `last_model`
(where it differs) the weights a resumed run trains on from.
"""
from __future__ import annotations

import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from pipeline.adapt.losses import AdaptLossConfig, adaptation_loss, entropy_threshold
from pipeline.adapt.validation import heldout_error, hold_out_views
from pipeline.pose.estimator import PoseEstimator
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.orient import facing_source
from pipeline.pose.predict import predict_many_views
from pipeline.pose.samples import PersonSample, encode_batch
from pipeline.pose.train import ScheduleSettings, load_checkpoint
from pipeline.pose.volume import CubeConfig
from pipeline.checkpoints import save_checkpoint_file
from sim.errors import UserError
from sim.labels import keypoints_seen
from sim.rng import rng_for
from sim.typed_config import first_difference

TERMS = ("2d", "3d", "prior")
SELECT = ("heldout", "last")


@dataclass
class AdaptConfig(ScheduleSettings):
    epochs: int = 4
    batch_size: int = 8
    lr: float = 3e-4
    seed: int = 0
    progress: bool = True
    terms: list = field(default_factory=lambda: list(TERMS))   # ablation: a subset of TERMS
    loss: AdaptLossConfig = field(default_factory=AdaptLossConfig)
    # each training step sees every person in a random view (rotation about the vertical through
    # the cube centre, sub-voxel shift; seeded per epoch and sample), its pseudo-label moved with
    # it. Measured (docs/adapt.md): with plain views the fused network ends 2-3 mm worse than
    # direct transfer; with random views it ends level with it. Also measured and dropped: pseudo-labels
    # from 8 test-time views (no gain at 8x the bank's cost) and BatchNorm statistics frozen at the
    # pretrained ones (2.6 mm worse than updating them from the target batches)
    augment: bool = True
    # constant | cosine (per step over `epochs`, from lr down to lr * lr_min_factor; the pose
    # training's schedule, pipeline.pose.train.scheduled_lr). Measured on the default study's
    # target (pipeline.analysis.adapt_fit, fused, one view, 76 test persons; docs/adapt.md): after
    # 4 epochs 30.9 mm at constant 1e-4, 29.7 at 3e-4 cosine; 28.2 after 12 epochs at constant 3e-4
    lr_schedule: str = "cosine"
    lr_min_factor: float = 0.05
    # label-free model selection (pipeline.adapt.validation, docs/adapt.md "Held-out views"): from
    # this fraction of the persons seen in two or more views one view is removed (the adaptation
    # never sees it) and predicted from the others after every epoch. select "heldout": the output
    # weights are the epoch's, or the pretrained ones, with the lowest held-out error (capped per
    # joint at heldout_cap, in pixels / focal length); "last": the last epoch's (the paper's)
    heldout_fraction: float = 0.25
    heldout_cap: float = 0.05
    select: str = "heldout"
    # with select "heldout": after the last epoch also the pretrained and the last epoch's weights
    # averaged with each alpha, (1 - alpha) x pretrained + alpha x last, are candidates ([] = the
    # epochs only); docs/adapt.md, "The pretrained and the adapted weights averaged"
    mix_alphas: list = field(default_factory=lambda: [0.25, 0.5, 0.75])

    def __post_init__(self):
        if isinstance(self.loss, dict):
            self.loss = AdaptLossConfig(**self.loss)
        self.validate()

    def validate(self):
        self.validate_schedule()
        if not 0 <= self.heldout_fraction < 1:
            raise ValueError(f"heldout_fraction: must be in [0, 1), got {self.heldout_fraction}")
        if not self.heldout_cap > 0:
            raise ValueError(f"heldout_cap: must be > 0 (pixels / focal length), got {self.heldout_cap}")
        if self.select not in SELECT:
            raise ValueError(f"select: must be one of {list(SELECT)}, got {self.select!r}")
        if self.select == "heldout" and self.heldout_fraction == 0:
            raise ValueError("select: 'heldout' needs heldout_fraction > 0 (or select: last)")
        bad = [a for a in self.mix_alphas if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0 < a < 1]
        if bad or list(self.mix_alphas) != sorted(set(self.mix_alphas)):
            raise ValueError(f"mix_alphas: increasing numbers strictly between 0 and 1 (0 and 1 are the pretrained "
                             f"and the last epoch's weights, candidates anyway), got {self.mix_alphas}")
        bad = [t for t in self.terms if t not in TERMS]
        if bad or not self.terms:
            raise ValueError(f"terms: must be a non-empty subset of {list(TERMS)}, got {self.terms}")
        self.loss.validate()

    def fingerprint(self) -> dict:
        """What a resumed run must share with the run that wrote the checkpoint."""
        d = asdict(self)
        d.pop("progress")
        if self.lr_schedule == "constant":
            d.pop("epochs")   # more epochs may be added to a finished run (a schedule over epochs: not)
        return d


def _estimator_from(ck: dict, path) -> PoseEstimator:
    for key in ("model", "model_cfg", "cube_cfg"):
        if key not in ck:
            raise UserError(f"{path}: checkpoint lacks '{key}' (not a pose checkpoint of this project)")
    est = PoseEstimator(PoseModelConfig(**ck["model_cfg"]), CubeConfig(**ck["cube_cfg"]))
    est.load_state_dict(ck["model"])
    return est


def interpolated_state(pretrained: dict, adapted: dict, alpha: float) -> dict:
    """(1 - alpha) x pretrained + alpha x adapted, tensor by tensor (weights and BatchNorm running
    statistics; counters taken from the adapted), on the adapted's device: alpha 0 and 1 give the
    two state dicts exactly."""
    out = {}
    for k, a in adapted.items():
        p = pretrained[k].to(a.device)
        out[k] = (1 - alpha) * p + alpha * a if a.is_floating_point() else a.clone()
    return out


def kept_weights(epoch: int, alpha: float = 1.0) -> str:
    """The weights a selection kept, in words (epoch 0-based; -1 the pretrained ones)."""
    if epoch < 0:
        return "the pretrained weights"
    if alpha == 1:
        return f"epoch {epoch + 1}'s weights"
    return f"the pretrained and epoch {epoch + 1}'s weights averaged ({1 - alpha:g} / {alpha:g})"


def _sample_keys(samples: Sequence[PersonSample]) -> list[list[int]]:
    return [[int(s.frame_index), int(s.person_id)] for s in samples]


def pseudo_labels(estimator: PoseEstimator, samples: Sequence[PersonSample], batch_size: int = 16,
                  encodings: dict | None = None):
    """The bank entries: joints (N, K, 3) and maximum joint entropy (N,) of every sample.
    `encodings`: kept by the caller between refreshes of the same samples (predict_many_views)."""
    joints, entropy = predict_many_views({"m": estimator}, list(samples), batch_size,
                                         encodings=encodings)[0]["m"]
    return joints.astype(np.float32), entropy.max(-1).astype(np.float32)


def _random_views(batch, pseudo, cube: CubeConfig, seed: int, epoch: int, idx,
                  source: str = "detections", random: bool = True):
    """Each sample in a random view (angle uniform, or with cube.orient facing a turn within
    +-orient_jitter of the person's facing; shift up to one voxel; rng_for(seed, "adapt_view",
    epoch, sample)) and its pseudo-label (K, 3) moved the same way. `random=False` (augment off):
    the plain view, which under cube.orient facing is still the facing frame (the network was
    trained in it; the world axes would show it persons in orientations it never saw)."""
    from pipeline.pose.orient import reference_rotation
    from pipeline.pose.predict import _view
    from sim.geometry import rotation_z

    views, labels = [], []
    for s, label, i in zip(batch, pseudo, idx):
        rng = rng_for(seed, "adapt_view", epoch, int(i))
        angle, shift = float(rng.uniform(0, 2 * np.pi)), rng.uniform(0, 1, 3) * cube.spacing
        ref = reference_rotation(s, cube, source)
        if not random:
            angle, shift = (0.0 if ref is None else ref[0]), np.zeros(3)
            if angle == 0.0:
                views.append(s)
                labels.append(np.asarray(label, np.float64))
                continue
        elif ref is not None:
            angle = ref[0] + ref[1] * (angle / np.pi - 1)
        c = np.asarray(s.center, np.float64)
        views.append(_view(s, angle, shift))
        labels.append((np.asarray(label, np.float64) - c) @ rotation_z(angle).T + c)
    return views, np.stack(labels)


def save_adapt_checkpoint(path, est: PoseEstimator, opt, epoch: int, bank: dict, history: list,
                          cfg: AdaptConfig, pretrained: str, keys: list, selected: dict | None = None,
                          epoch_selection: dict | None = None):
    """`model`: the selected weights (load_estimator reads them); `last_model`, where they differ:
    the weights after `epoch`, which a resumed run continues from (with `optimizer`);
    `epoch_selection`, where a mix of weights was selected after the last epoch: the selection
    among the epochs it was compared with, which a run given more epochs goes on from."""
    current = est.state_dict()
    selected = selected or {"epoch": epoch, "state": current}
    alpha = float(selected.get("alpha", 1.0))
    extra = {} if selected["epoch"] == epoch and alpha == 1 else {"last_model": current}
    save_checkpoint_file({"model": selected["state"], **extra, "optimizer": opt.state_dict(), "epoch": int(epoch),
                          "selected_epoch": int(selected["epoch"]), "selected_alpha": alpha,
                          "model_cfg": asdict(est.model_cfg), "cube_cfg": asdict(est.cube_cfg),
                          "bank_joints": torch.from_numpy(bank["joints"]),
                          "bank_entropy": torch.from_numpy(bank["entropy"]),
                          "history": history, "adapt_cfg": cfg.fingerprint(), "pretrained": str(pretrained),
                          "sample_keys": keys,
                          **({"epoch_selection": {k: epoch_selection[k] for k in ("epoch", "error", "state")}}
                             if epoch_selection is not None else {})}, path)


def two_views(sample: PersonSample) -> bool:
    """Whether some joint of the sample's 2D detections is seen in two or more views."""
    return bool((keypoints_seen(sample.det2d).sum(0) >= 2).any())   # (V, J) -> per joint


# Below this many views per detected joint the adaptation mostly did not help (docs/adapt.md,
# "How many views", sixteen target rigs): it made the fused network worse on 6 of the 8 rigs
# measured under it (+0.6 to +17.4 mm; better on mvor and drawn33, -1.9 and -4.4, the two rigs where
# direct transfer was worse than DLT) and better on 7 of the 8 at it or above (-0.3 to -4.6 mm;
# drawn36 +1.2, where direct transfer was already at the supervised oracle). With few views the 2D
# term has little redundancy to average the 2D detections' errors out. A tendency, not a rule:
# FEW_VIEWS_EVIDENCE is what the warning and the report say of it.
FEW_VIEWS_PER_JOINT = 3.0
FEW_VIEWS_EVIDENCE = ("under 3 views per detected joint the adaptation made the fused network worse on 6 of the "
                      "8 target rigs measured, at 3 or more better on 7 of the 8")


def joint_view_counts(samples: Sequence[PersonSample]) -> np.ndarray:
    """(samples x J,) the number of views each joint of each sample is detected in."""
    seen = [keypoints_seen(s.det2d).sum(0) for s in samples]                 # (J,) per sample
    return np.concatenate(seen) if seen else np.zeros(0, dtype=int)


def views_per_joint(samples: Sequence[PersonSample]) -> float:
    """Mean number of views a detected joint is seen in, over the samples' joints seen at all (0
    when none is): a label-free measure of how far the 2D term can average 2D errors out."""
    counts = joint_view_counts(samples)
    counts = counts[counts > 0]
    return float(counts.mean()) if len(counts) else 0.0


def adapt(samples: Sequence[PersonSample], pretrained, out_path, cfg: AdaptConfig | None = None,
          device: str | torch.device = "cpu",
          on_epoch_end: Callable[[int, PoseEstimator, dict], dict | None] | None = None
          ) -> tuple[PoseEstimator, list[dict]]:
    """Adapt the estimator of checkpoint `pretrained` on `samples`; writes `out_path` (a pose
    checkpoint that pipeline.pose.train.load_estimator reads, plus the bank and history) after
    every epoch and resumes from it. Returns the estimator and one history entry per epoch:
    mean loss parts, the number of persons whose pseudo-label passed the entropy gate, and
    whatever `on_epoch_end(epoch, estimator, bank)` returns (e.g. the MPJPE on a labelled copy)."""
    cfg = cfg or AdaptConfig()
    samples = list(samples)
    if not samples:
        raise ValueError("samples: the adaptation set is empty")
    if not any(two_views(s) for s in samples):
        # measured (docs/adapt.md, "Rigs with few views"): on a one-camera rig the 2D term fits the
        # image and leaves depth free, and the fused network lost 17 mm by adapting
        print("adapt: warning: no target person is seen in two views; the 2D term cannot fix depth "
              "and adaptation may make the network worse", file=sys.stderr)
    elif (vpj := views_per_joint(samples)) < FEW_VIEWS_PER_JOINT:
        print(f"adapt: warning: a detected joint is seen in {vpj:.1f} views on average (under "
              f"{FEW_VIEWS_PER_JOINT:g}): {FEW_VIEWS_EVIDENCE} (docs/adapt.md, \"How many views\"); "
              + ("the held-out views decide whether its weights are kept (select: heldout)"
                 if cfg.select == "heldout" else "compare with direct transfer"), file=sys.stderr)
    train, held = hold_out_views(samples, cfg.heldout_fraction, cfg.seed)
    if cfg.select == "heldout" and not held:
        print("adapt: warning: no target person has two views with enough detected joints to hold one "
              "out; the adaptation cannot be validated, so the pretrained weights are kept (select: last "
              "keeps the last epoch's)", file=sys.stderr)
    out_path = Path(out_path)
    base = load_checkpoint(pretrained)
    torch.manual_seed(cfg.seed)
    est = _estimator_from(base, pretrained).to(device)
    opt = torch.optim.Adam(est.parameters(), lr=cfg.lr)
    keys = _sample_keys(samples)
    grid = est.cube_cfg.grid
    lam = entropy_threshold(cfg.loss.entropy_lambda, grid)
    start, history = 0, []
    # the samples' plain-view inputs, encoded once for every refresh of the bank (its cost is the
    # encoding; ~2 MB a person at 32^3, freed when the run ends)
    plain_views: dict = {}
    if out_path.exists():
        ck = load_checkpoint(out_path)
        found = first_difference(ck.get("adapt_cfg"), cfg.fingerprint(), "pose.adapt.")
        if found:
            key, old, new = found
            raise UserError(f"{out_path}: an adaptation with another config is there ({key} = {old!r}, this run "
                            f"{new!r}; it resumes only its own run); delete it or use a different output path")
        if ck.get("model_cfg") != base["model_cfg"] or ck.get("cube_cfg") != base["cube_cfg"]:
            raise UserError(f"{out_path}: adapts another model/cube than {pretrained}; delete it or use a "
                            "different output path")
        if ck.get("sample_keys") != keys:
            raise UserError(f"{out_path}: an adaptation to another set of target persons is there (another "
                            "target rig or split?); delete it or use a different output path")
        est.load_state_dict(ck.get("last_model", ck["model"]))
        opt.load_state_dict(ck["optimizer"])
        start, history = int(ck["epoch"]) + 1, list(ck["history"])
        bank = {"joints": ck["bank_joints"].numpy(), "entropy": ck["bank_entropy"].numpy()}
        last = history[-1] if history else {}
        selected = {"epoch": int(ck.get("selected_epoch", ck["epoch"])), "state": ck["model"],
                    "alpha": float(ck.get("selected_alpha", 1.0)), "error": last.get("selected_heldout_2d")}
        if start < cfg.epochs and "mix_heldout_2d" in last:
            # more epochs for a finished run: its mixes of weights were scored after what was then
            # the last epoch; go on from the choice among the epochs, as an uninterrupted run
            # would, that entry as it would be (the checkpoint then byte for byte that run's)
            if "epoch_selection" in ck:
                selected = {**ck["epoch_selection"], "epoch": int(ck["epoch_selection"]["epoch"])}
            last.pop("mix_heldout_2d")
            last.update({"selected_epoch": selected["epoch"], "selected_alpha": 1.0,
                         "selected_heldout_2d": selected["error"]})
        pretrained_error = last.get("heldout_2d_pretrained")
    else:
        bank = dict(zip(("joints", "entropy"), pseudo_labels(est, train, encodings=plain_views)))
        pretrained_error = heldout_error(bank["joints"], held, cfg.heldout_cap)
        # epoch -1: the pretrained weights, kept when no epoch predicts the held-out views better
        selected = {"epoch": -1, "state": base["model"], "error": pretrained_error}
    lidar, camera = est.uses_lidar, est.uses_camera
    K = est.model_cfg.num_joints
    from tqdm import tqdm

    for epoch in range(start, cfg.epochs):
        order = rng_for(cfg.seed, "adapt_shuffle", epoch).permutation(len(samples))
        kept = int((bank["entropy"] < lam).sum())
        sums, steps = {}, 0
        est.train()
        bar = tqdm(range(0, len(order), cfg.batch_size), desc=f"adapt {est.model_cfg.modality} "
                   f"epoch {epoch + 1}/{cfg.epochs}", disable=not cfg.progress, leave=False)
        steps_per_epoch = len(bar)
        for b0 in bar:
            for group in opt.param_groups:
                group["lr"] = cfg.lr_at((epoch + steps / steps_per_epoch) / cfg.epochs)
            idx = order[b0:b0 + cfg.batch_size]
            batch = [train[i] for i in idx]
            pseudo = bank["joints"][idx]
            if cfg.augment or est.cube_cfg.orient != "world":
                batch, pseudo = _random_views(batch, pseudo, est.cube_cfg, cfg.seed, epoch, idx,
                                              facing_source(camera), random=cfg.augment)
            t = encode_batch(batch, est.cube_cfg, lidar=lidar, camera=camera, num_joints=K)
            joints, _ = est(t["occupancy"].to(device), t["heatmaps"].to(device), t["center"].to(device))
            loss, parts = adaptation_loss(
                joints, t["cameras"], t["det2d"].to(device),
                torch.from_numpy(np.ascontiguousarray(pseudo, np.float32)).to(device),
                torch.from_numpy(bank["entropy"][idx]).to(device), cfg.loss, grid, terms=cfg.terms)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + v
            steps += 1
            bar.set_postfix(loss=f"{sums['total'] / steps:.3f}")
        bank = dict(zip(("joints", "entropy"), pseudo_labels(est, train, encodings=plain_views)))
        error = heldout_error(bank["joints"], held, cfg.heldout_cap)
        # select heldout without a held-out view: nothing says the adaptation helped, the pretrained
        # weights stay (measured on the one-camera rig: adapting cost 17 mm, docs/adapt.md)
        if cfg.select == "last" or (error is not None and selected["error"] is not None
                                    and error < selected["error"]):
            selected = {"epoch": epoch, "error": error,
                        "state": {k: v.detach().clone() for k, v in est.state_dict().items()}}
        entry = {"epoch": epoch, "kept_pseudo_labels": kept, "persons": len(samples),
                 **{k: v / max(steps, 1) for k, v in sums.items() if k != "gated"},
                 "mean_max_entropy": float(bank["entropy"].mean()),
                 "heldout_views": len(held), "heldout_2d": error, "heldout_2d_pretrained": pretrained_error,
                 "selected_epoch": selected["epoch"], "selected_alpha": selected.get("alpha", 1.0),
                 "selected_heldout_2d": selected["error"]}
        if on_epoch_end is not None:
            entry.update(on_epoch_end(epoch, est, bank) or {})
        history.append(entry)
        save_adapt_checkpoint(out_path, est, opt, epoch, bank, history, cfg, pretrained, keys, selected)
    if history and "mix_heldout_2d" not in history[-1] and cfg.select == "heldout" and cfg.mix_alphas and held:
        # after the last epoch (once: a resumed finished run finds it in the history)
        among_epochs = selected
        selected, mixes = _select_mix(est, base["model"], selected, train, held, cfg, plain_views,
                                      history[-1]["epoch"])
        history[-1].update({"mix_heldout_2d": mixes, "selected_epoch": selected["epoch"],
                            "selected_alpha": selected.get("alpha", 1.0), "selected_heldout_2d": selected["error"]})
        save_adapt_checkpoint(out_path, est, opt, history[-1]["epoch"], bank, history, cfg, pretrained, keys, selected,
                              epoch_selection=None if selected is among_epochs else among_epochs)
    if history and (selected["epoch"] != history[-1]["epoch"] or selected.get("alpha", 1.0) != 1):
        est.load_state_dict(selected["state"])
        if held:   # (without held-out views the warning above said why)
            which = kept_weights(selected["epoch"], selected.get("alpha", 1.0))
            print(f"adapt: kept {which}: they predict the {len(held)} held-out views best (error "
                  f"{selected['error']:.4f} against {history[-1]['heldout_2d']:.4f} after the last epoch; "
                  "docs/adapt.md, \"Held-out views\"; select: last keeps the last epoch's)", file=sys.stderr)
    return est.eval(), history


def _select_mix(est: PoseEstimator, pretrained_state: dict, selected: dict, train, held, cfg: AdaptConfig,
                encodings: dict, epoch: int) -> tuple[dict, dict]:
    """The pretrained and the current (last epoch's) weights averaged with each of cfg.mix_alphas,
    scored on the held-out views as the epochs are; returns the selection (a mix where one is
    strictly better than `selected`, ties to the smaller alpha) and each alpha's held-out error.
    `est` is left with the last epoch's weights."""
    last = {k: v.detach().clone() for k, v in est.state_dict().items()}
    errors = {}
    for alpha in cfg.mix_alphas:
        mixed = interpolated_state(pretrained_state, last, alpha)
        est.load_state_dict(mixed)
        error = heldout_error(pseudo_labels(est, train, encodings=encodings)[0], held, cfg.heldout_cap)
        errors[f"{alpha:g}"] = error
        if error is not None and selected["error"] is not None and error < selected["error"]:
            selected = {"epoch": epoch, "alpha": float(alpha), "error": error, "state": mixed}
    est.load_state_dict(last)
    return selected, errors
