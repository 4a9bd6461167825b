"""Per-node sensors: a heterogeneous rig (Mid-40 + Mid-100 + 32-channel spinning LiDAR, one distorted
camera, one node posed by full extrinsics) in one YAML file; existing presets unchanged."""
import numpy as np
import pytest

from sim.config import ConfigError, load_config
from tests.labelcheck import assert_labels_consistent
from tests.simdata import compose_raw

HET = ["rig=heterogeneous", "rig.num_people=2", "frames=2", "output.progress=false",
       "render.scale=0.1"]


def test_heterogeneous_rig_resolves_each_nodes_sensors():
    from sim.rigs import build_cameras, build_lidars

    cfg = load_config(compose_raw(*HET))
    cams, lidars = build_cameras(cfg.rig), build_lidars(cfg.rig, cfg.lidar)
    assert [l.model_config.model for l in lidars] == ["mid40", "mid100", "multiline"]
    assert [l.pattern.num_rays for l in lidars] == [10_000, 30_000, 32 * 900]
    assert [(c.width, c.height) for c in cams] == [(1920, 1080), (1280, 960), (1920, 1080)]
    assert [bool(np.any(c.dist)) for c in cams] == [False, True, False]
    # node2 is posed by its extrinsics: the camera is exactly them, the LiDAR 0.3 m above its centre
    node2 = cfg.rig.nodes[2]
    np.testing.assert_allclose(cams[2].R, node2.extrinsics.R)
    np.testing.assert_allclose(lidars[2].pose[:3, 3], cams[2].center + [0, 0, 0.3], atol=1e-9)


def test_heterogeneous_rig_simulates_with_consistent_labels(tmp_path):
    from sim.dataset import SimDataset
    from sim.generate import generate_dataset

    cfg = load_config(compose_raw(*HET))
    out = generate_dataset(cfg, out=tmp_path / "het")
    ds = SimDataset(out)
    assert [l.model["model"] for l in ds.rig.lidars] == ["mid40", "mid100", "multiline"]
    assert "channels" not in ds.rig.lidars[0].model and ds.rig.lidars[2].model["channels"] == 32
    assert_labels_consistent(out, cfg)


@pytest.mark.parametrize("overrides, key", [
    (["rig.nodes.0.lidar.model=hdl64"], "rig.nodes[0].lidar.model: unknown model"),
    (["+rig.nodes.0.lidar.channels=16"], "rig.nodes[0].lidar.channels: unknown key"),
    (["rig.nodes.1.camera.fx=-5"], "rig.nodes[1].camera.fx: focal length"),
    (["+rig.nodes.0.camera=null", "rig.nodes.0.lidar=null"], "rig.nodes[0].camera: node node0 has neither"),
    (["rig.nodes.2.extrinsics.R=[[1,0,0],[0,1,0],[0,0.5,1]]"], "rig.nodes[2].extrinsics.R: not a rotation"),
    (["rig.nodes.1.target=[40.0,40.0,0.9]"], "rig.nodes[1].target: camera node1 does not see"),
    (["render.width=320"], "render.width: the rig's cameras have different resolutions"),
    (["rig.nodes.2.extrinsics.t=[nan,0.9,7.0]"], "rig.nodes[2].extrinsics.t[0]: must be finite"),
    (["rig.nodes.2.extrinsics.t=[0.0,0.9,-7.0]"], "rig.nodes[2].extrinsics: camera node2 does not see"),
    (["+rig.nodes.0.lidar_pose=[[1,0,0,0],[0,1,0,0],[0,0,2,1],[0,0,0,1]]"], "rig.nodes[0].lidar_pose: not a rotation"),
    (["+rig.nodes.0.extrinsics={R:[[1,0,0],[0,1,0],[0,0,1]],t:[0,0,1]}"], "rig.nodes[0].position: give either"),
    (["rig.nodes.1.lidar=velodyne"], "rig.nodes[1].lidar.model: unknown model 'velodyne'"),
    # a LiDAR aimed away from the area (the camera still sees it): its window takes in nothing
    (["+rig.nodes.0.lidar_pose=[[-1,0,0,-7],[0,-1,0,0],[0,0,1,2.2],[0,0,0,1]]"],
     "rig.nodes[0].lidar_pose: LiDAR node0 (mid40) sees nothing of the capture area"),
    (["rig.nodes.2.lidar.vertical_fov_deg=[40.0,60.0]"],
     "rig.nodes[2].extrinsics: LiDAR node2 (multiline) sees nothing"),
])
def test_bad_node_sensors_name_the_key(overrides, key):
    with pytest.raises(ConfigError) as e:
        load_config(compose_raw(*HET, *overrides))
    assert key in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_node_without_camera_or_lidar():
    from sim.rigs import build_cameras, build_lidars

    cfg = load_config(compose_raw(*HET, "+rig.nodes.0.camera=null", "rig.nodes.1.lidar=null"))
    assert [c.name for c in build_cameras(cfg.rig)] == ["node1", "node2"]
    assert [l.name for l in build_lidars(cfg.rig, cfg.lidar)] == ["node0", "node2"]


def test_node_lidar_mapping_without_model_overrides_the_group_default():
    cfg = load_config(compose_raw("rig=panoptic", "+rig.nodes.0.lidar.fov_deg=30.0"))
    from sim.rigs import build_lidars

    lidars = build_lidars(cfg.rig, cfg.lidar)
    assert lidars[0].model_config.model == "mid40" and lidars[0].model_config.fov_deg == 30.0
    assert lidars[1].model_config.fov_deg == 38.4


def test_lidar_group_list_is_refused_not_merged(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from sim.config import check_group_overrides

    with pytest.raises(ConfigError, match=r"lidar=\[mid40,mid100\]: selects several lidar options"):
        check_group_overrides(["lidar=[mid40,mid100]"])
    check_group_overrides(["lidar=mid40", "rig.nodes.0.lidar=mid100", "-m", "rig=basketball,panoptic"])
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-m", "sim", "lidar=[mid40,mid100]", f"out={tmp_path}/x",
                        f"hydra.run.dir={tmp_path}/h"], capture_output=True, text=True, cwd=root,
                       timeout=120)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "lidar=[mid40,mid100]" in lines[0], r.stderr
    assert not (tmp_path / "x").exists()


def test_cli_bad_node_sensor_is_one_line_before_any_work(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-m", "sim", "rig=heterogeneous", "rig.nodes.1.lidar.model=hdl64",
                        f"out={tmp_path}/x", f"hydra.run.dir={tmp_path}/h"], capture_output=True,
                       text=True, cwd=root, timeout=120)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode == 2 and lines == [
        "config error: rig.nodes[1].lidar.model: unknown model 'hdl64'; choose one of "
        "['mid100', 'mid40', 'multiline', 'random']"], r.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("rig", ["basketball", "panoptic", "mvor"])
def test_every_preset_generates_consistent_labels(rig, tmp_path):
    from sim.generate import generate_dataset

    cfg = load_config(compose_raw(f"rig={rig}", "rig.num_people=2", "frames=1", "render=none",
                                  "output.progress=false", "lidar.integration_s=0.05"))
    assert_labels_consistent(generate_dataset(cfg, out=tmp_path / rig), cfg)


def test_a_rig_without_any_camera_simulates_lidar_only_frames(tmp_path):
    """LiDAR-only nodes everywhere: the frames hold points and 3D labels, and the per-view columns
    (2D joints, detections) have no view; the occlusion test crashed on zero cameras before."""
    from omegaconf import OmegaConf

    from sim.dataset import SimDataset
    from sim.generate import generate_dataset
    from sim.rigs import build_cameras

    data = OmegaConf.to_container(compose_raw("rig=panoptic", "rig.num_people=2", "frames=2", "render=none",
                                              "output.progress=false", "lidar.integration_s=0.05"), resolve=True)
    for node in data["rig"]["nodes"]:
        node["camera"] = None
    cfg = load_config(data)
    assert build_cameras(cfg.rig) == []
    out = generate_dataset(cfg, out=tmp_path / "lidar_only")
    f = SimDataset(out).frame(1)
    assert len(f.points) > 100 and (f.point_person >= 0).any() and len(f.cameras) == 0
    assert f.det2d.shape == (len(f.person_ids), 0, 15, 3) and f.joints15.shape == (len(f.person_ids), 15, 3)
    # the label-free adaptation links boxes to 2D detections: without a camera it says so
    from pipeline.adapt.data import detector_boxes, target_samples
    from pipeline.detect import ClusterDetector, DetectorConfig
    from sim.errors import UserError

    with pytest.raises(UserError, match="no person box was linked.*has no camera"):
        target_samples(SimDataset(out), detector_boxes(ClusterDetector(DetectorConfig())))
