"""Non-learned baselines (DLT triangulation)."""
from pipeline.baselines.dlt import triangulate_dlt, triangulate_joints

__all__ = ["triangulate_dlt", "triangulate_joints"]
