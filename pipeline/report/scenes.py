"""The report's pictures of scenes: the rigs' bird's-eye layouts (sim.preview.draw_layout) and
skeleton overlays (pipeline.pose.infer.render_overlay) on a simulated test frame and on the real
BasketBall frame. Every projection goes through sim.geometry.Camera (inside those two functions);
nothing here re-derives a camera or a rig: a rig comes from a dataset's meta.json, or, before the
dataset exists, from the study's split config composed as the simulate stage composes it.

Each function returns (png bytes, caption) or a one-line note saying why the picture is absent."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from pipeline.report.figures import image_png


def split_rig(data_dir: Path, params: dict):
    """(rig name, cameras, LiDARs as (name, pose, model), bounds, where they came from) of the split
    at `data_dir`: its meta.json when simulated, else the split's config in params.yaml; or a
    one-line note when neither exists."""
    meta_path = Path(data_dir) / "meta.json"
    if meta_path.is_file():
        from sim.dataset import read_meta, rig_name_of, rig_settings

        meta, rig = read_meta(meta_path)
        lidars = [(l.name, l.pose, l.model.get("model", "?")) for l in rig.lidars]
        return (rig_name_of(meta) or Path(data_dir).name, rig.cameras, lidars, rig_settings(meta)["bounds"],
                f"calibration of {meta_path}")
    from sim.config import load_config
    from sim.rigs import build_cameras, build_lidars
    from sim.stage import split_params

    name = Path(data_dir).name
    split = (params.get("splits") or {}).get(name)
    if not isinstance(split, dict):
        return f"not drawn: {data_dir} is not simulated (dvc repro simulate) and params.yaml has no split {name!r}"
    cfg = load_config(split_params(params, name, split, Path(data_dir).parent))
    lidars = [(l.name, l.pose, l.model_config.model) for l in build_lidars(cfg.rig, cfg.lidar)]
    return (cfg.rig.name, build_cameras(cfg.rig), lidars, cfg.rig.bounds,
            f"params.yaml splits.{name} ({data_dir} not simulated yet)")


def rig_name(data_dir: Path, params: dict, fallback: str) -> str:
    """The name of the rig the split at `data_dir` was (or will be) simulated with; `fallback` when
    neither its data nor its split config exists."""
    rig = split_rig(data_dir, params)
    return fallback if isinstance(rig, str) else str(rig[0])


def rig_layout(data_dir: Path, params: dict, title: str):
    """The bird's-eye layout of the rig of the split at `data_dir` (split_rig)."""
    from sim.preview import draw_layout

    rig = split_rig(data_dir, params)
    if isinstance(rig, str):
        return rig
    _, cameras, lidars, bounds, source = rig
    img = draw_layout(cameras, lidars, bounds, size=560,
                      title=f"{title}: {len(cameras)} cameras, {len(lidars)} LiDARs")
    return image_png(img), f"{title}: bird's-eye view of the sensor layout (from the {source})"


def _render(images, cameras, poses, det2d) -> bytes:
    """render_overlay's picture, reduced to a 256-colour palette (deterministic median cut): the
    real frame's photographs would otherwise make a megabyte of PNG in the HTML."""
    import io

    from PIL import Image

    from pipeline.pose.infer import render_overlay

    with tempfile.TemporaryDirectory() as tmp:
        out = render_overlay(images, cameras, poses, Path(tmp) / "overlay.png", det2d=det2d, width=1024)
        img = Image.open(io.BytesIO(out.read_bytes())).convert("RGB")
    return image_png(img.quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE))


class _OneFrame:
    """One frame of a dataset, as the pose stage's sample builders read a dataset."""

    def __init__(self, ds, index: int):
        self.ds, self.index = ds, index

    def __len__(self):
        return 1

    def frame(self, i: int, labels: bool = True):
        return self.ds.frame(self.index, labels=labels)


def sim_overlay(data_dir: Path, checkpoint: Path, detector_checkpoint: Path | None, enlarge: float,
                match_m: float, frame: int = 0):
    """The fused model's 3D poses on a simulated test frame, projected into its camera images; the
    persons the detector finds (as the pose stage's evaluation crops them), or the ground-truth
    boxes without a detector checkpoint."""
    from pipeline.metrics import mpjpe
    from pipeline.pose.infer import PersonPose
    from pipeline.pose.predict import predict
    from pipeline.pose.samples import samples_from_frame
    from pipeline.pose.stage import detected_samples
    from pipeline.pose.train import load_estimator
    from sim.dataset import SimDataset

    if not (Path(data_dir) / "meta.json").is_file():
        return f"not drawn: {data_dir} is not simulated (dvc repro simulate)"
    ds = SimDataset(data_dir)
    if not ds.meta.get("images", False):
        return f"not drawn: {data_dir} was simulated without camera images"
    if not Path(checkpoint).is_file():
        return f"not drawn: {checkpoint} not trained (dvc repro pretrain)"
    est = load_estimator(checkpoint)
    samples = []
    crops = "ground-truth boxes (no detector checkpoint)"
    if detector_checkpoint is not None and Path(detector_checkpoint).is_file():
        from pipeline.detect import load_detector
        from sim.dataset import DatasetError

        try:
            samples, _ = detected_samples(_OneFrame(ds, frame), load_detector(detector_checkpoint), 10 ** 6, 0,
                                          enlarge, match_m, "report_overlay")
            crops = f"the persons the detector ({detector_checkpoint}) finds"
        except DatasetError:   # it found no one on this frame: the picture still shows the model
            crops = f"ground-truth boxes (the detector {detector_checkpoint} found no person on this frame)"
    if not samples:
        samples = [s for s in samples_from_frame(ds.frame(frame), enlarge=enlarge) if s.joints15 is not None]
    if not samples:
        return f"not drawn: frame {frame} of {data_dir} holds no labelled person"
    joints, entropy = predict(est, samples)
    gt = np.stack([s.joints15 for s in samples])
    err = mpjpe(joints, gt)
    # one person, close up (ten people spread over a court are a few pixels each): the one the
    # LiDAR sees best, in the two views where it appears tallest; its prediction (red) and ground
    # truth (green)
    k = int(np.argmax([len(s.points) for s in samples]))
    s = samples[k]
    tall = []
    for cam in s.cameras:
        uv, depth = cam.project(gt[k])
        seen = cam.in_image(uv) & (depth > 0)
        tall.append(float(np.ptp(uv[:, 1])) if seen.all() else 0.0)
    views = sorted(np.argsort(tall, kind="stable")[::-1][:2].tolist())
    # the stored images are a fraction of the calibrated size: drawn at full size, so the skeleton
    # lines are as thin as on a real frame once the close-up is scaled down
    images = [_full_size(ds.frame(frame).images()[v], s.cameras[v]) for v in views]
    poses = [PersonPose(s.person_id, joints[k], entropy[k], s.center, len(s.points)),
             PersonPose(s.person_id, gt[k], np.zeros(len(gt[k])), s.center, len(s.points), "ground truth")]
    png = _render(images, [s.cameras[v] for v in views], poses, None)
    names = ", ".join(s.cameras[v].name or str(v) for v in views)
    return png, (f"simulated test frame {frame} of {data_dir}, person {s.person_id} ({len(s.points)} LiDAR "
                 f"points) in views {names}: the fused model's 3D joints ({checkpoint}) projected into the "
                 f"cameras (red) and the ground truth (green); crops: {crops}; MPJPE of this person "
                 f"{mpjpe(joints[k], gt[k]):.1f} mm, of the frame's {len(samples)} persons {err:.1f} mm")


def _full_size(image: np.ndarray, cam):
    from PIL import Image

    img = Image.fromarray(image).convert("RGB")
    return np.asarray(img.resize((cam.width, cam.height), Image.Resampling.BICUBIC))


def real_overlay(examples: Path | None, checkpoint: Path, frame: int = 0):
    """The fused model on the real BasketBall frame (LiCamPose example data, its provided 2D poses)."""
    from pipeline.io.licampose import load_licampose
    from pipeline.pose.infer import estimate_poses
    from pipeline.pose.train import load_estimator
    from pipeline.pose2d.source import det2d_for_licampose

    if examples is None:   # the study's committed report: the example images are licensed, never copied
        return ("not drawn in the committed report: it would embed the LiCamPose example images, which stay "
                "outside the repository; to see it: python -m pipeline.report --params params.yaml --out "
                "/tmp/report --licampose-examples ../shared/licampose_examples")
    root = Path(examples) / "BasketBall_example"
    if not root.is_dir():
        return (f"not drawn: the real BasketBall example ({root or '../shared/licampose_examples'}"
                "/BasketBall_example) is not on this machine")
    if not Path(checkpoint).is_file():
        return f"not drawn: {checkpoint} not trained (dvc repro pretrain)"
    fr = load_licampose(root, frame)
    det, _ = det2d_for_licampose(root, fr, "provided")
    poses = estimate_poses(load_estimator(checkpoint), fr.points, fr.cameras, det,
                           person_points=fr.person_points, person_ids=fr.person_ids,
                           crop_scene=bool(fr.meta.get("scene_cloud")))
    placed = [p for p in poses if np.isfinite(p.joints).all()]
    png = _render(fr.image_paths, fr.cameras, poses, det)
    hmax = np.mean([p.entropy.max() for p in placed]) if placed else float("nan")
    return png, (f"real BasketBall frame {frame} ({root}): the fused model ({checkpoint}, trained on simulated "
                 f"data only) on the provided 2D poses (white dots) and the scene's points around each "
                 f"person's cloud; {len(placed)} of {len(poses)} persons placed, mean max joint entropy "
                 f"{hmax:.2f} nats (no 3D labels to score)")
