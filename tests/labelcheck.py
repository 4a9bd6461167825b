"""The project's label-consistency checks for any simulated dataset (any rig): 2D labels are the
projections of the 3D joints, visibility implies being in the image, every person point lies on its
own avatar's surface and inside its box, and every point lies on a ray of its own LiDAR's pattern."""
from __future__ import annotations

import numpy as np


def _pattern_rays(model: dict) -> np.ndarray | None:
    """All directions (sensor frame) the LiDAR model can fire, or None for the random pattern."""
    from sim.lidar import LidarModelConfig, MultilinePattern, RosettePattern

    pattern = LidarModelConfig.from_mapping(model, "lidar").make_pattern()
    if isinstance(pattern, RosettePattern):
        table = pattern.table().astype(np.float64)
        return np.concatenate([table @ rot.T for rot in pattern._unit_rotations])
    if isinstance(pattern, MultilinePattern):
        return pattern.unit_table(0)[1].astype(np.float64)
    return None


def assert_labels_consistent(ds_path, cfg, frames=None) -> None:
    import open3d as o3d
    from scipy.spatial import cKDTree

    from pipeline.crops import points_in_box
    from sim.dataset import SimDataset
    from sim.generate import _simulator

    ds = SimDataset(ds_path)
    sim = _simulator(cfg)  # the generator's own (cached) simulator of this config: its scene
    assert ds.num_views == len(sim.cameras) and len(ds.rig.lidars) == len(sim.lidars)
    rays = [_pattern_rays(l.model) for l in ds.rig.lidars]
    trees = [None if r is None else cKDTree(r) for r in rays]
    for i in frames if frames is not None else range(len(ds)):
        f = ds.frame(i)
        for v, cam in enumerate(f.cameras):
            uv, _ = cam.project(f.joints15.astype(np.float64))
            np.testing.assert_allclose(f.joints2d[:, v], uv, atol=1e-2)
            assert np.array_equal(f.in_image[:, v], cam.in_image(uv))
        assert not np.any(f.visible & ~f.in_image)
        assert set(np.unique(f.point_lidar)) <= set(range(len(ds.rig.lidars)))
        for s, lid in enumerate(ds.rig.lidars):
            pts = f.points[f.point_lidar == s].astype(np.float64)
            assert len(pts) > 0, f"lidar {lid.name} returns no points"
            if trees[s] is None:
                continue
            d = (pts - lid.pose[:3, 3]) @ lid.pose[:3, :3]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            gap, _ = trees[s].query(d)
            # on one of its own pattern's rays (angle << the spacing between models' rays)
            assert np.quantile(np.degrees(gap), 0.99) < 0.05, lid.name
        sf = sim.scene.frame(i)
        for p, pid in enumerate(sf.person_ids):
            pts = f.points[f.point_person == pid]
            if len(pts) < 10:
                continue
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(sf.vertices[p].astype(np.float32)),
                                o3d.core.Tensor(sf.faces.astype(np.uint32)))
            dist = scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
            assert np.percentile(dist, 95) < 0.05
            assert points_in_box(pts, f.boxes[p], enlarge=0.05).mean() > 0.97
        assert np.all(f.point_part[f.point_person < 0] == -1)
        if ds.meta.get("images"):
            for cam, img in zip(f.cameras, f.images()):
                s = ds.rig.image_scale
                assert img.shape[:2] == (round(cam.height * s), round(cam.width * s))
