"""rig=random: drawn per sequence seed from documented ranges; 20 seeds generate tiny datasets
whose labels pass the consistency checks (one with images); the layout preview draws it."""
from collections import Counter

import numpy as np
import pytest

from sim.config import ConfigError, load_config
from tests.labelcheck import assert_labels_consistent
from tests.simdata import compose_raw

TINY = ["rig=random", "rig.num_people=1", "frames=1", "render=none", "output.progress=false",
        "lidar.integration_s=0.02", "raycast_faces=1000"]


def drawn(seed, *extra):
    return load_config(compose_raw("rig=random", f"seed={seed}", *extra)).rig


def test_random_rig_is_seeded_per_sequence_and_spans_its_ranges():
    rigs = [drawn(s) for s in range(20)]
    again = drawn(7)
    assert [n.position for n in again.nodes] == [n.position for n in rigs[7].nodes]
    assert [n.position for n in drawn(7, "rig.random.seed_offset=1").nodes] != [n.position for n in rigs[7].nodes]
    counts = Counter(len(r.nodes) for r in rigs)
    assert set(counts) <= set(range(2, 7)) and len(counts) >= 3
    nodes = [n for r in rigs for n in r.nodes]
    models = Counter(n.lidar["model"] for n in nodes)
    assert set(models) == {"mid40", "mid100", "multiline"}
    sizes = {(n.camera["width"], n.camera["height"]) for n in nodes}
    assert len(sizes) == 4
    distorted = [any(n.camera["dist"]) for n in nodes]
    assert 0.2 < np.mean(distorted) < 0.8
    for r in rigs:
        xmin, xmax, ymin, ymax = r.bounds
        for n in r.nodes:
            x, y, z = n.position
            assert 0.8 <= z <= 4.0 and not (xmin < x < xmax and ymin < y < ymax)  # outside the area
            hfov = 2 * np.degrees(np.arctan(n.camera["width"] / 2 / n.camera["fx"]))
            assert 45.0 - 1e-6 <= hfov <= 100.0 + 1e-6
    assert rigs[0].random is None  # the drawn nodes are the rig (meta.json records them)


def test_rig_seed_gives_every_sequence_the_same_drawn_rig():
    """rig.random.rig_seed: one drawn rig for all splits of a study (an adaptation target), the
    rig sequence `rig_seed` would draw on its own."""
    fixed = [drawn(s, "rig.random.rig_seed=7") for s in (0, 1, 2000)]
    assert all(r.nodes == drawn(7).nodes for r in fixed)
    assert drawn(0).nodes != drawn(7).nodes


def test_random_rig_ranges_are_validated():
    for override, key in (("rig.random.rig_seed=-1", "rig.random.rig_seed: expected null or an integer"),
                          ("rig.random.nodes=[3,1]", "rig.random.nodes"),
                          ("+rig.random.lidar_models.hdl64=1.0", "rig.random.lidar_models.hdl64: unknown model"),
                          ("rig.random.hfov_deg=[10.0,175.0]", "rig.random.hfov_deg")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[")):
            load_config(compose_raw("rig=random", override))


def test_random_rigs_over_20_seeds_generate_consistent_labels(tmp_path):
    from sim.generate import generate_dataset

    for seed in range(20):
        cfg = load_config(compose_raw(*TINY, f"seed={seed}"))
        out = generate_dataset(cfg, out=tmp_path / f"s{seed}")
        assert_labels_consistent(out, cfg)


def test_random_rig_with_images_and_its_layout(tmp_path):
    from PIL import Image

    from sim.dataset import SimDataset
    from sim.generate import generate_dataset
    from sim.preview import layout_from_overrides, preview

    cfg = load_config(compose_raw(*TINY, "seed=5", "render=default", "render.scale=0.05"))
    out = generate_dataset(cfg, out=tmp_path / "img")
    assert_labels_consistent(out, cfg)
    ds = SimDataset(out)
    assert ds.meta["images"] and len(ds.frame(0).images()) == len(cfg.rig.nodes)
    sheet = Image.open(preview(out, 0, tmp_path / "p.png"))
    layout = Image.open(layout_from_overrides(["rig=random", "seed=5"], tmp_path / "layout.png"))
    assert sheet.width > 0 and np.asarray(layout).max() > 0


def test_every_shipped_rig_preset_validates_and_the_drawn_ones_are_one_rig_per_seed():
    """Every conf/rig option composes and passes the config checks (sensors resolve, cameras see
    the area): `dvc exp run -S study.target_rig=NAME` with any of them gets past validation. The
    drawn presets (random with rig_seed) are one rig for every split, the rig of their seed."""
    from pathlib import Path

    from sim.app import CONF_DIR

    names = sorted(p.stem for p in (Path(CONF_DIR) / "rig").glob("*.yaml"))
    assert {"basketball", "panoptic", "pair", "single", "drawn7", "drawn12", "drawn21", "drawn24"} <= set(names)
    for name in names:
        rig = load_config(compose_raw(f"rig={name}")).rig
        assert rig.nodes and rig.name == name, name
    drawn_presets = [n for n in names if n.startswith("drawn")]
    assert len(drawn_presets) >= 8
    for name, seed in ((n, int(n[len("drawn"):])) for n in drawn_presets):
        a, b = (load_config(compose_raw(f"rig={name}", f"seed={s}")).rig for s in (0, 3000))
        assert [n.position for n in a.nodes] == [n.position for n in b.nodes] == [n.position for n in drawn(seed).nodes]


def test_a_rig_without_any_lidar_simulates_an_empty_cloud(tmp_path):
    """Camera-only nodes everywhere (lidar_models: only `none`): the frames hold no points, with
    the same columns, and every label (2D, 3D, detections) as on any rig; it crashed before."""
    from sim.dataset import SimDataset
    from sim.generate import generate_dataset

    cfg = load_config(compose_raw(*TINY, "seed=5", "+rig.random.lidar_models.none=1.0",
                                  *(f"rig.random.lidar_models.{m}=0" for m in ("mid40", "mid100", "multiline"))))
    from sim.rigs import build_lidars

    assert cfg.rig.nodes and build_lidars(cfg.rig, cfg.lidar) == []
    out = generate_dataset(cfg, out=tmp_path / "cams")
    f = SimDataset(out).frame(0)
    assert f.points.shape == (0, 3) and len(f.point_person) == 0 and len(f.det2d) == len(f.person_ids) >= 1
    assert_labels_consistent(out, cfg)
    # the label-free adaptation finds its persons in the LiDAR: on this rig it says why it has none
    from pipeline.adapt.data import detector_boxes, target_samples
    from pipeline.detect import ClusterDetector, DetectorConfig
    from sim.errors import UserError

    with pytest.raises(UserError, match="no person box was linked.*holds no LiDAR point"):
        target_samples(SimDataset(out), detector_boxes(ClusterDetector(DetectorConfig())))
    # and so does the pose stage's evaluation on detector crops (pointing to ground-truth boxes)
    from pipeline.pose.stage import detected_samples
    from sim.dataset import DatasetError

    with pytest.raises(DatasetError, match="holds no LiDAR point.*ground-truth boxes"):
        detected_samples(SimDataset(out), ClusterDetector(DetectorConfig()), 10, 0, 0.2, 0.5, "test")
