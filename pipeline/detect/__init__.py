"""Person detection and tracking in the merged LiDAR cloud (see docs/detection.md).

Two detectors with one call signature `detector(points, intensity=None) -> Detections`:
PointPillars (learned, `load_detector(checkpoint)`) and the clustering baseline (`ClusterDetector`).
Boxes everywhere are (cx, cy, cz, l, w, h, yaw), world frame, z up, metres."""
from __future__ import annotations

from .boxes import iou_matrix, rotated_nms
from .cluster import detect_clusters
from .config import ClusterConfig, DetectorConfig
from sim.config import ConfigError
from .evaluate import APResult, average_precision, evaluate_detections
from .ground import GroundPlane, estimate_ground, sanitize_points
from pipeline.io.clouds import read_cloud
from .pointpillars import Detections, PointPillarsDetector, build_model, load_detector
from .track import Tracker, TrackerConfig, track_sequence, tracking_metrics
from .train import train_detector


class ClusterDetector:
    """The non-learned baseline with the detector call signature; crops to the configured x/y range."""

    def __init__(self, cfg: DetectorConfig | None = None):
        self.cfg = (cfg or DetectorConfig()).validate()

    def __call__(self, points, intensity=None, ground: GroundPlane | None = None) -> Detections:
        boxes, scores = detect_clusters(points, intensity, self.cfg.cluster, ground=ground,
                                        xy_range=(self.cfg.x_range, self.cfg.y_range), seed=self.cfg.seed)
        return Detections(boxes, scores)


# A person's box reaches past the area its centre moves in (a rig's `bounds`).
AREA_MARGIN_M = 1.0


def rig_area(dataset, margin: float = AREA_MARGIN_M):
    """((xmin, ymin), (xmax, ymax)) of a simulated dataset's capture area (meta.json's
    config.rig.bounds, the rig's settings, not a label) widened by `margin`; None when its meta
    does not say (a test's stand-in, an imported capture)."""
    from sim.dataset import rig_settings

    bounds = rig_settings(getattr(dataset, "meta", None)).get("bounds")
    if not (isinstance(bounds, (list, tuple)) and len(bounds) == 4):
        return None
    xmin, xmax, ymin, ymax = (float(b) for b in bounds)
    return (xmin - margin, ymin - margin), (xmax + margin, ymax + margin)


def covering(detector, area):
    """`detector` over an x/y range that covers `area` ((lo, hi) x/y corners, or None: as is):
    its own range when that covers it (the grid it was trained on, as on the study's preset
    rigs), else the union of the two. Its features are local (heights and offsets within a
    pillar or a cluster), so the trained network detects on any site's grid: a rig whose area
    lies off the training grid (an imported calibration's world frame) is still searched whole."""
    from dataclasses import replace

    from .background import SequenceDetector

    cfg = getattr(detector, "cfg", None)
    if area is None or cfg is None:
        return detector
    if isinstance(detector, SequenceDetector):   # widen the detector inside, then a fresh model
        return SequenceDetector(covering(detector.detector, area), detector.background)
    (lo_x, lo_y), (hi_x, hi_y) = area
    (x0, x1), (y0, y1) = cfg.x_range, cfg.y_range
    if x0 <= lo_x and hi_x < x1 and y0 <= lo_y and hi_y < y1:
        return detector
    import copy

    wider = copy.copy(detector)      # the same network (and refiner), another grid
    wider.cfg = replace(cfg, x_range=(min(x0, float(lo_x)), max(x1, float(hi_x) + 1e-3)),
                        y_range=(min(y0, float(lo_y)), max(y1, float(hi_y) + 1e-3))).validate()
    return wider


def make_detector(method: str, cfg: DetectorConfig | None = None, checkpoint=None, **overrides):
    """'cluster' -> ClusterDetector(cfg); 'pointpillars' -> load_detector(checkpoint, **overrides)."""
    if method == "cluster":
        return ClusterDetector(cfg)
    if method == "pointpillars":
        if checkpoint is None:
            raise ConfigError("checkpoint: the pointpillars method needs a trained checkpoint (.pt)")
        return load_detector(checkpoint, **overrides)
    raise ConfigError(f"method: must be 'cluster' or 'pointpillars', got {method!r}")


__all__ = ["APResult", "ClusterConfig", "ClusterDetector", "Detections", "DetectorConfig", "GroundPlane",
           "PointPillarsDetector", "Tracker", "TrackerConfig", "average_precision", "build_model",
           "covering", "detect_clusters", "estimate_ground", "evaluate_detections", "iou_matrix", "load_detector",
           "make_detector", "read_cloud", "rig_area", "rotated_nms", "sanitize_points", "track_sequence",
           "tracking_metrics", "train_detector"]
