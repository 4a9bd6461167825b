"""End-to-end simulator tests on a tiny dataset: labels agree with geometry, determinism, resume,
and the reader API (pyarrow / pandas / DuckDB / SimDataset)."""
import numpy as np
import pyarrow.parquet as pq
import pytest

from sim import shards
from sim.dataset import DatasetError, SimDataset
from tests.simdata import tiny_config, tiny_dataset  # noqa: F401  (fixture)


def tables_equal(a, b) -> bool:
    """Column-wise equality that treats NaN == NaN (missed detections are NaN)."""
    import pyarrow as pa

    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        ca, cb = a.column(name).combine_chunks(), b.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(ca.type):
            ca, cb = ca.flatten(), cb.flatten()
        if pa.types.is_floating(ca.type):
            if not np.array_equal(ca.to_numpy(), cb.to_numpy(), equal_nan=True):
                return False
        elif not ca.equals(cb):
            return False
    return True


def test_stored_2d_is_projection_of_stored_3d(tiny_dataset):
    ds = SimDataset(tiny_dataset)
    assert len(ds) == 4 and ds.num_views == 5
    for i in range(len(ds)):
        f = ds.frame(i)
        assert f.joints15.shape == (2, 15, 3) and f.joints2d.shape == (2, 5, 15, 2)
        for v, cam in enumerate(f.cameras):
            uv, _ = cam.project(f.joints15.astype(np.float64))
            np.testing.assert_allclose(f.joints2d[:, v], uv, atol=1e-2)
            assert np.array_equal(f.in_image[:, v], cam.in_image(uv))
        assert not np.any(f.visible & ~f.in_image)
        # detections are near the truth where detected, and NaN with score 0 where missed
        det = f.det2d
        hit = det[..., 2] > 0
        assert hit.mean() > 0.5
        err = np.linalg.norm(det[..., :2] - f.joints2d, axis=-1)[hit & f.visible]
        assert np.median(err) < 10
        assert np.all(np.isnan(det[~hit][:, :2]))


def test_person_points_lie_on_their_avatar_surface(tiny_dataset):
    import open3d as o3d

    from sim.generate import FrameSimulator

    cfg = tiny_config()
    sim = FrameSimulator(cfg)
    ds = SimDataset(tiny_dataset)
    f = ds.frame(1)
    sf = sim.scene.frame(1)
    for p, pid in enumerate(sf.person_ids):
        pts = f.points[f.point_person == pid]
        assert len(pts) > 50, "each person is seen by the LiDARs"
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(sf.vertices[p].astype(np.float32)),
                            o3d.core.Tensor(sf.faces.astype(np.uint32)))
        dist = scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
        # 2 cm range noise (1 sigma): nearly all points within a few cm of the surface
        assert np.percentile(dist, 95) < 0.05
        # body parts are labelled on person points only
        assert np.all(f.point_part[f.point_person == pid] >= 0)
    assert np.all(f.point_part[f.point_person < 0] == -1)
    # boxes contain the person's points
    from pipeline.crops import points_in_box

    for p, pid in enumerate(f.person_ids):
        inside = points_in_box(f.points[f.point_person == pid], f.boxes[p], enlarge=0.05)
        assert inside.mean() > 0.97


def test_same_seed_same_tables_other_seed_differs(tiny_dataset, tmp_path):
    from sim.generate import generate_dataset

    again = generate_dataset(tiny_config(), out=tmp_path / "again")
    for t in shards.TABLES:
        a = pq.read_table(tiny_dataset / "shard-00001" / f"{t}.parquet")
        b = pq.read_table(again / "shard-00001" / f"{t}.parquet")
        assert tables_equal(a, b), f"table {t} differs between two runs with the same seed"
    other = generate_dataset(tiny_config("seed=7", "frames=2"), out=tmp_path / "other")
    a = pq.read_table(tiny_dataset / "shard-00000" / "persons.parquet").column("joints15")
    b = pq.read_table(other / "shard-00000" / "persons.parquet").column("joints15")
    assert not a.equals(b)


def test_interrupted_run_leaves_no_partial_shard_and_resumes(tiny_dataset, tmp_path, monkeypatch):
    from sim import generate

    cfg = tiny_config()
    out = tmp_path / "resume"
    real_write = shards.pq.write_table
    calls = {"n": 0}

    def flaky_write(table, path, **kw):
        calls["n"] += 1
        if calls["n"] == 8:  # in the middle of the second shard
            raise KeyboardInterrupt("simulated interruption")
        return real_write(table, path, **kw)

    monkeypatch.setattr(shards.pq, "write_table", flaky_write)
    with pytest.raises(KeyboardInterrupt):
        generate.generate_dataset(cfg, out=out)
    assert shards.shard_complete(out, 0)
    assert not (out / "shard-00001").exists(), "no partial shard directory"
    assert (out / "shard-00001.tmp").exists()
    with pytest.raises(DatasetError, match="shard-00001"):
        SimDataset(out).frame(3)
    monkeypatch.setattr(shards.pq, "write_table", real_write)
    done = []
    orig = generate.generate_shard
    monkeypatch.setattr(generate, "generate_shard", lambda c, o, s, **kw: done.append(s) or orig(c, o, s, **kw))
    generate.generate_dataset(cfg, out=out)
    assert done == [1], "the complete shard is skipped"
    assert not (out / "shard-00001.tmp").exists()
    for t in shards.TABLES:
        assert tables_equal(pq.read_table(out / "shard-00001" / f"{t}.parquet"),
                            pq.read_table(tiny_dataset / "shard-00001" / f"{t}.parquet"))
    # a different config into the same directory is refused
    with pytest.raises(ValueError, match="another seed: 0 there, 3 here"):
        generate.generate_dataset(tiny_config("seed=3"), out=out)
    # another setting at the same seed is named, with both values
    with pytest.raises(ValueError, match=r"another config: lidar\.fov_deg: .* there, .* here"):
        generate.generate_dataset(tiny_config("lidar.fov_deg=30"), out=out)


def test_rerun_into_a_damaged_dataset_simulates_the_damaged_shard_again(tiny_dataset, tmp_path, monkeypatch):
    """Rerunning the generator into a complete dataset checks every shard file against its
    recorded sha256: a damaged one is named and its shard simulated again, to the same bytes; the
    intact shards are kept."""
    import json
    import shutil

    from sim import generate

    out = tmp_path / "copy"
    shutil.copytree(tiny_dataset, out)
    victim = out / "shard-00001" / "points.parquet"
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    done = []
    orig = generate.generate_shard
    monkeypatch.setattr(generate, "generate_shard", lambda c, o, s, **kw: done.append(s) or orig(c, o, s, **kw))
    with pytest.warns(RuntimeWarning, match=r"shard-00001/points.parquet: content changed"):
        generate.generate_dataset(tiny_config(), out=out)
    assert done == [1]
    for f in sorted(p.relative_to(tiny_dataset) for p in tiny_dataset.rglob("*") if p.is_file()):
        assert (out / f).read_bytes() == (tiny_dataset / f).read_bytes(), f
    # an intact dataset: nothing simulated again
    done.clear()
    generate.generate_dataset(tiny_config(), out=out)
    assert done == []
    # a table lost from a shard: named, and the shard simulated again
    (out / "shard-00000" / "views.parquet").unlink()
    with pytest.warns(RuntimeWarning, match=r"shard-00000: incomplete \(no views.parquet\)"):
        generate.generate_dataset(tiny_config(), out=out)
    assert done == [0]
    assert (out / "shard-00000" / "views.parquet").read_bytes() == (tiny_dataset / "shard-00000" / "views.parquet").read_bytes()
    # a reader opening an unfinished dataset (no checksums yet) is told so
    meta = json.loads((out / "meta.json").read_text())
    del meta["checksums"]
    shards.write_meta(out / "meta.json", meta)
    with pytest.warns(RuntimeWarning, match="an unfinished dataset"):
        SimDataset(out)


def test_reader_api_and_plain_parquet_access(tiny_dataset):
    import duckdb
    import pandas as pd

    ds = SimDataset(tiny_dataset)
    f = ds.frame(2, labels=False)
    assert f.joints15 is None and f.point_person is None and f.boxes is None
    assert f.points.shape[1] == 3 and f.det2d is None and f.person_ids is None   # grouping by person: a label
    assert len(f.detections) == 5 and all(d.shape[1:] == (15, 3) for d in f.detections)
    assert ds.frame(2).det2d.shape == (2, 5, 15, 3)
    imgs = ds.frame(2).images()
    assert len(imgs) == 5 and imgs[0].shape == (108, 192, 3) and imgs[0].max() > 0
    depth = ds.images(2, depth=True)
    assert depth[0].max() > 1.0  # metres
    samples = list(ds.persons())
    assert len(samples) == 8 and samples[0].joints15.shape == (15, 3)
    assert len(samples[0].points) > 0
    df = pd.read_parquet(tiny_dataset / "shard-00000" / "persons.parquet")
    assert list(df["frame"]) == [0, 0, 1, 1]
    n = duckdb.sql(f"SELECT count(*) FROM '{tiny_dataset}/*/points.parquet' WHERE person >= 0").fetchall()[0][0]
    assert n == sum(int((ds.frame(i).point_person >= 0).sum()) for i in range(4))
    md = pq.read_schema(tiny_dataset / "shard-00000" / "views.parquet").metadata
    assert md[b"licam.schema_version"] == b"1"


def test_corrupt_or_missing_files_give_one_line_errors(tiny_dataset, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(tiny_dataset, bad)
    (bad / "shard-00000" / "points.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(DatasetError) as e:
        SimDataset(bad).frame(0)
    assert "points.parquet" in str(e.value) and "\n" not in str(e.value)
    (bad / "meta.json").write_text("{")
    with pytest.raises(DatasetError, match="meta.json"):
        SimDataset(bad)
    with pytest.raises(DatasetError, match="not found"):
        SimDataset(tmp_path / "nowhere")


def test_depth_image_sampling_agrees_with_ray_casting(tmp_path):
    """The paper-faithful LiDAR (rosette samples of a depth image) sees the same people."""
    from sim.generate import FrameSimulator

    a = FrameSimulator(tiny_config("render=none")).simulate(0)
    b = FrameSimulator(tiny_config("render=none", "lidar_sampling=depth_image")).simulate(0)
    for pid in a.person_ids:
        na, nb = (a.point_person == pid).sum(), (b.point_person == pid).sum()
        assert na > 50 and abs(int(na) - int(nb)) < 0.2 * na
        ca = a.points[a.point_person == pid].mean(axis=0)
        cb = b.points[b.point_person == pid].mean(axis=0)
        assert np.linalg.norm(ca - cb) < 0.05


def test_a_dataset_whose_meta_records_no_rig_settings_still_reads_and_previews(tiny_dataset, tmp_path):
    """meta.json's config.rig (name, capture area) has one reader, sim.dataset.rig_settings: a dataset
    written without it (another tool's, an older export) gives {} there, no name, no detector area,
    and the preview falls back to the frame's points' extent instead of a KeyError."""
    import json
    import shutil

    from pipeline.detect import rig_area
    from sim.dataset import rig_name_of, rig_settings
    from sim.preview import preview

    ds = SimDataset(tiny_dataset)
    assert rig_settings(ds.meta)["name"] == "panoptic" == rig_name_of(ds.meta)
    assert rig_area(ds) is not None
    root = tmp_path / "no_config"
    shutil.copytree(tiny_dataset, root)
    meta = json.loads((root / "meta.json").read_text())
    del meta["config"], meta["meta_sha256"]
    shards.write_meta(root / "meta.json", meta)
    bare = SimDataset(root)
    assert rig_settings(bare.meta) == {} and rig_name_of(bare.meta) is None and rig_area(bare) is None
    assert rig_settings(None) == {} and rig_settings({"config": {"rig": "basketball"}}) == {}
    assert preview(root, 0, tmp_path / "p.png").stat().st_size > 0
