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
           "detect_clusters", "estimate_ground", "evaluate_detections", "iou_matrix", "load_detector",
           "make_detector", "read_cloud", "rotated_nms", "sanitize_points", "track_sequence",
           "tracking_metrics", "train_detector"]
