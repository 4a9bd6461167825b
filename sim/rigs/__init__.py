"""Sensor rigs: turn a RigConfig into calibrated cameras and posed LiDARs (one place for both).

A node's sensors are resolved here from its own keys and the rig's defaults (sim.config.NodeConfig):
`node_camera_config` / `node_lidar_config` give the effective configs (None: the node has no such
sensor), `build_cameras` / `build_lidars` the sensor objects in node order. The importers and
exporters of calibration files live in `sim.rigs.calibration` (`python -m sim.rigs`), the random
rig in `sim.rigs.random_rig`.
"""
from __future__ import annotations

import numpy as np

from sim.geometry import Camera, lidar_look_at


def node_camera_config(rig, index: int):
    """The CameraConfig of node `index` (None: no camera), validated; errors name the node key."""
    from sim.config import DEFAULT_SENSOR, CameraConfig, build_dataclass, to_plain

    node = rig.nodes[index]
    spec = node.camera
    if spec is None:
        return None
    if spec == DEFAULT_SENSOR:
        return rig.camera
    if isinstance(spec, CameraConfig):
        return spec
    return build_dataclass(CameraConfig, {**to_plain(rig.camera), **spec}, f"rig.nodes[{index}].camera")


def node_lidar_config(rig, index: int, default):
    """The LiDAR model config of node `index` (None: no LiDAR); `default` is the `lidar` group."""
    from sim.config import DEFAULT_SENSOR
    from sim.lidar import LidarModelConfig

    spec = rig.nodes[index].lidar
    if spec is None:
        return None
    if isinstance(spec, str) and spec == DEFAULT_SENSOR:
        return default
    return LidarModelConfig.from_mapping(spec, f"rig.nodes[{index}].lidar", base=default)


def node_camera(node, cfg) -> Camera:
    """The calibrated camera of a node from its pose keys and a resolved CameraConfig."""
    if node.extrinsics is None:
        return Camera.look_at(node.position, node.target, width=cfg.width, height=cfg.height,
                              fx=cfg.fx, fy=cfg.fy, cx=cfg.cx, cy=cfg.cy, dist=np.asarray(cfg.dist),
                              name=node.name)
    K = np.array([[cfg.fx, 0.0, (cfg.width - 1) / 2 if cfg.cx is None else cfg.cx],
                  [0.0, cfg.fy, (cfg.height - 1) / 2 if cfg.cy is None else cfg.cy],
                  [0.0, 0.0, 1.0]])
    return Camera(K=K, R=node.extrinsics.R, t=node.extrinsics.t, width=cfg.width,
                  height=cfg.height, dist=np.asarray(cfg.dist, dtype=np.float64), name=node.name)


def build_cameras(rig) -> list[Camera]:
    """One camera per node that has one, in node order (the dataset's views)."""
    cams = []
    for i, node in enumerate(rig.nodes):
        cfg = node_camera_config(rig, i)
        if cfg is not None:
            cams.append(node_camera(node, cfg))
    return cams


def node_lidar_pose(node) -> np.ndarray:
    """4x4 sensor->world pose of a node's LiDAR: `lidar_pose`, else `lidar_offset` from the camera
    centre, aimed at the node's target (with extrinsics and no target: along the optical axis)."""
    if node.lidar_pose is not None:
        return np.asarray(node.lidar_pose, dtype=np.float64)
    eye = np.add(node.centre(), node.lidar_offset)
    return lidar_look_at(eye, node.aim())


def lidar_poses(rig, lidar_cfg=None) -> list[tuple[str, np.ndarray]]:
    """(name, 4x4 sensor->world) per node that has a LiDAR (all nodes when `lidar_cfg` is None)."""
    out = []
    for i, node in enumerate(rig.nodes):
        if lidar_cfg is not None and node_lidar_config(rig, i, lidar_cfg) is None:
            continue
        out.append((node.name, node_lidar_pose(node)))
    return out


def build_lidars(rig, lidar_cfg) -> list:
    """One LiDAR per node that has one, in node order: each of its node's model (`rig.nodes[i].lidar`)
    or the `lidar` group's. Nodes of one model share its pattern's direction table (cached)."""
    from sim.lidar import Lidar

    lidars = []
    for i, node in enumerate(rig.nodes):
        cfg = node_lidar_config(rig, i, lidar_cfg)
        if cfg is not None:
            lidars.append(Lidar.from_config(node.name, node_lidar_pose(node), cfg))
    return lidars


def scene_config_from_rig(rig, fps: float, frames: int):
    """The scene part of a rig preset (bounds, people, props, clutter clear of the nodes) as the scene
    module's config."""
    from sim.scene import SceneConfig

    xmin, xmax, ymin, ymax = rig.bounds
    return SceneConfig(num_people=rig.num_people, num_frames=frames, fps=fps, xmin=xmin, xmax=xmax,
                       ymin=ymin, ymax=ymax, props=list(rig.props), clutter=rig.clutter,
                       clear_xy=[node.centre()[:2].tolist() for node in rig.nodes])
