"""Sensor rigs: turn a RigConfig into calibrated cameras and posed LiDARs (one place for both)."""
from __future__ import annotations

import numpy as np

from sim.geometry import Camera, lidar_look_at


def build_cameras(rig) -> list[Camera]:
    c = rig.camera
    cams = []
    for node in rig.nodes:
        cams.append(Camera.look_at(node.position, node.target, width=c.width, height=c.height,
                                   fx=c.fx, fy=c.fy, cx=c.cx, cy=c.cy, dist=np.asarray(c.dist),
                                   name=node.name))
    return cams


def lidar_poses(rig) -> list[tuple[str, np.ndarray]]:
    """(name, 4x4 sensor->world) per node; the LiDAR sits `lidar_offset` above the camera and is
    aimed at the same target."""
    out = []
    for node in rig.nodes:
        eye = np.add(node.position, node.lidar_offset)
        out.append((node.name, lidar_look_at(eye, node.target)))
    return out


def build_lidars(rig, lidar_cfg) -> list:
    """One LiDAR per node, all of the configured model (`lidar=` group)."""
    from sim.lidar import Lidar

    return [Lidar.from_config(name, pose, lidar_cfg) for name, pose in lidar_poses(rig)]


def scene_config_from_rig(rig, fps: float, frames: int):
    """The scene part of a rig preset (bounds, people, props) as the scene module's config."""
    from sim.scene import SceneConfig

    xmin, xmax, ymin, ymax = rig.bounds
    return SceneConfig(num_people=rig.num_people, num_frames=frames, fps=fps, xmin=xmin, xmax=xmax,
                       ymin=ymin, ymax=ymax, props=list(rig.props))
