"""Bad inputs to the simulator, its output folder and its datasets (issue 13): each gives one line
that names the key or file, exit status 2 (sim.verify: 1 for bad files), and writes or deletes
nothing. Most cases call the command-line handler in-process (fast); a handful run the real
commands in subprocesses to prove it end to end."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from sim import shards
from sim.dataset import DatasetError, SimDataset
from tests.simdata import compose_raw, tiny_config

ROOT = Path(__file__).resolve().parents[1]
FAST = ["rig=panoptic", "render=none", "frames=2", "rig.num_people=1", "lidar.integration_s=0.02",
        "output.progress=false"]


def only_line(text: str) -> str:
    lines = [l for l in text.strip().splitlines() if l.strip()]
    assert len(lines) == 1, text
    return lines[0]


def listing(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*")) if path.is_dir() else []


def run_cli(capsys, overrides) -> str:
    """sim.app.run, the handler `python -m sim` runs inside Hydra; returns its one stderr line."""
    from sim.app import run

    with pytest.raises(SystemExit) as e:
        run(compose_raw(*overrides))
    assert e.value.code == 2
    return only_line(capsys.readouterr().err)


# --- config overrides: validated before anything is written ------------------------------------
BAD_OVERRIDES = [
    (["lidar.rate_hz=1e-9"], "lidar.rate_hz"),
    (["lidar.integration_s=1e-7"], "lidar.integration_s"),
    (["lidar.integration_s=1e6"], "lidar.integration_s"),
    (["lidar.rate_hz=1e13"], "lidar.rate_hz"),
    (["lidar.integration_s=0.1", "lidar.rate_hz=1e9"], "lidar.rate_hz"),
    (["lidar.rosette_step_rad=1e-12"], "lidar.rosette_step_rad"),
    (["lidar=multiline", "lidar.channels=1000000"], "lidar.channels"),
    (["lidar=multiline", "lidar.horizontal_resolution_deg=1e-6"], "lidar.horizontal_resolution_deg"),
    (["lidar=random", "lidar.rate_hz=1e-3"], "lidar.rate_hz"),
    (["lidar.integration_s=0"], "lidar.integration_s"),
    (["lidar.fov_deg=-10"], "lidar.fov_deg"),
    (["lidar.noise.hard_max_range_m=0.5"], "lidar.noise.min_range_m"),
    (["render=default", "render.width=1000000"], "render.width"),
    (["render=default", "render.height=100000"], "render.height"),
    (["render=default", "render.scale=50"], "render.scale"),
    (["render=default", "render.scale=0"], "render.scale"),
    (["rig.num_people=100000"], "rig.num_people"),
    (["rig.num_people=200"], "rig.num_people"),
    (["rig.num_people=0"], "rig.num_people"),
    (["rig.bounds=[1,0,0,1]"], "rig.bounds"),
    (["rig.nodes.0.position=[3000,0,1.8]"], "rig.nodes[0].position: camera node0"),
    (["+rig.nodes.0.camera=null", "rig.nodes.0.position=[3000,0,1.8]"], "rig.nodes[0].position: LiDAR node0"),
    (["motion=amass", "motion.amass_files=[/nonexistent/clip.npz]"], "motion.amass_files[0]"),
    (["motion=amass", "motion.amass_files=[/tmp]"], "motion.amass_files[0]"),
    (["motion=amass"], "motion.amass_files"),
    (["frames=1000000000"], "frames"),
    (["frames=0"], "frames"),
    (["frames=-5"], "frames"),
    (["fps=1e-9"], "fps"),
    (["fps=1e6"], "fps"),
    (["fps=0"], "fps"),
    (["output.workers=1000000"], "output.workers"),
    (["output.workers=0"], "output.workers"),
    (["output.shard_frames=0"], "output.shard_frames"),
    (["seed=abc"], "seed"),
    (["raycaster=optix"], "raycaster"),
    (["raycast_faces=-1"], "raycast_faces"),
    (["lidar_sampling=sideways"], "lidar_sampling"),
    (["labels.det2d_swap_prob=1.5"], "labels.det2d_swap_prob"),
    (["out="], "out"),
]


@pytest.mark.parametrize("overrides, key", BAD_OVERRIDES, ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_bad_override_is_one_line_naming_the_key_and_writes_nothing(overrides, key, tmp_path, capsys):
    out = tmp_path / "ds"
    line = run_cli(capsys, FAST + overrides + ([] if overrides == ["out="] else [f"out={out}"]))
    assert line.startswith(("config error: ", "error: ")) and key in line, line
    assert not out.exists() and listing(tmp_path) == []


def test_garbage_amass_file_is_one_line(tmp_path, capsys):
    clip = tmp_path / "clip.npz"
    clip.write_bytes(b"not an npz file at all")
    line = run_cli(capsys, FAST + ["motion=amass", f"motion.amass_files=[{clip}]", f"out={tmp_path}/ds"])
    assert "motion.amass_files[0]" in line and not (tmp_path / "ds").exists()


# --- out=: absent, empty, or a dataset of this config; nothing else is touched -----------------
def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("keep me")
    line = run_cli(capsys, FAST + [f"out={f}"])
    assert str(f) in line and "not a folder" in line and f.read_text() == "keep me"


def test_out_below_a_file(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("keep me")
    line = run_cli(capsys, FAST + [f"out={f}/ds"])
    assert str(f) in line and f.read_text() == "keep me"


@pytest.mark.parametrize("path", ["/proc", "/proc/licam_dataset", "/", "/dev/null"])
def test_out_system_paths(path, capsys):
    line = run_cli(capsys, FAST + [f"out={path}"])
    assert path in line


def test_out_ordinary_folder_keeps_its_tmp_files(tmp_path, capsys):
    """The issue: `*.tmp` files of any folder were deleted before it was known to be a dataset."""
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "draft.tmp").write_text("a")
    (folder / "cache.tmp").mkdir()
    (folder / "cache.tmp" / "x").write_text("b")
    (folder / "report.pdf").write_text("c")
    before = listing(folder)
    line = run_cli(capsys, FAST + [f"out={folder}"])
    assert str(folder) in line and "not a dataset" in line
    assert listing(folder) == before and (folder / "draft.tmp").read_text() == "a"


def test_out_empty_folder_is_used(tmp_path):
    from sim.generate import prepare_output

    (tmp_path / "empty").mkdir()
    assert prepare_output(tmp_path / "empty", "f" * 16, 0) is False


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A tiny dataset (2 shards, images, all tables) for the cases that damage a copy of it."""
    from sim.generate import generate_dataset

    return generate_dataset(tiny_config("seed=5"), out=tmp_path_factory.mktemp("hard") / "ds")


def copy_of(dataset, tmp_path) -> Path:
    out = tmp_path / "copy"
    shutil.copytree(dataset, out)
    return out


def test_dataset_of_another_seed_is_refused_untouched(dataset, tmp_path, capsys):
    ds = copy_of(dataset, tmp_path)
    (ds / "shard-00000.tmp").mkdir()  # even the writer's own leftovers stay: not this config's dataset
    before = {p: p.stat().st_mtime_ns for p in ds.rglob("*")}
    line = run_cli(capsys, ["rig=panoptic", "rig.num_people=2", "frames=4", "output.shard_frames=2",
                            "output.progress=false", "render.scale=0.1", "lidar.integration_s=0.05",
                            "seed=6", f"out={ds}"])
    assert str(ds) in line and "already holds a dataset of another seed: 5 there, 6 here" in line
    assert {p: p.stat().st_mtime_ns for p in ds.rglob("*")} == before


@pytest.mark.parametrize("content", [b"\x00\xff\xfe binary", b"[1, 2]", b"{\"fingerprint\": ", b""])
def test_out_with_a_damaged_meta_json_is_refused_untouched(content, tmp_path, capsys):
    folder = tmp_path / "ds"
    folder.mkdir()
    (folder / "meta.json").write_bytes(content)
    (folder / "shard-00003.tmp").mkdir()
    line = run_cli(capsys, FAST + [f"out={folder}"])
    assert str(folder) in line
    assert listing(folder) == ["meta.json", "shard-00003.tmp"]


def test_resume_removes_only_its_own_leftovers(dataset, tmp_path):
    from sim.generate import generate_dataset

    ds = copy_of(dataset, tmp_path)
    shutil.rmtree(ds / "shard-00001")
    (ds / "shard-00001.tmp").mkdir()        # a killed write of shard 1
    (ds / "meta.json.12345.tmp").write_text("{")
    (ds / "my-notes.tmp").write_text("keep")  # not a name the writer makes
    generate_dataset(tiny_config("seed=5"), out=ds)
    assert (ds / "my-notes.tmp").read_text() == "keep"
    assert not (ds / "shard-00001.tmp").exists() and not (ds / "meta.json.12345.tmp").exists()
    assert (ds / "shard-00001" / "points.parquet").read_bytes() == \
        (dataset / "shard-00001" / "points.parquet").read_bytes()


# --- damaged datasets: sim.verify names every bad file, the reader names the file ---------------
def verify_lines(capsys, root) -> list[str]:
    from sim.verify import main

    with pytest.raises(SystemExit) as e:
        main([str(root)])
    assert e.value.code == 1
    return [l for l in capsys.readouterr().out.splitlines() if l.strip()]


def flip(path: Path, n: int = 8) -> None:
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + n] = bytes(b ^ 0xFF for b in data[mid:mid + n])
    path.write_bytes(bytes(data))


def test_intact_dataset_verifies(dataset, capsys):
    from sim.verify import main

    main([str(dataset)])
    assert only_line(capsys.readouterr().out).startswith("ok: ")
    SimDataset(dataset, verify=True)


@pytest.mark.parametrize("table", shards.TABLES)
def test_flipped_bytes_are_reported_by_verify_and_the_reader(table, dataset, tmp_path, capsys):
    ds = copy_of(dataset, tmp_path)
    bad = ds / "shard-00001" / f"{table}.parquet"
    flip(bad)
    assert verify_lines(capsys, ds) == [f"{bad}: content changed (its sha256 differs from the recorded one)"]
    with pytest.raises(DatasetError, match=str(bad)):
        SimDataset(ds, verify=True)


def test_rewritten_tables_with_rows_out_of_place_are_refused_naming_the_file(dataset, tmp_path, capsys):
    """The reader slices each frame's rows from tables sorted by frame: a table rewritten out of
    order gave one frame both frames' points and the other none, silently; rows of a frame of
    another shard were never read. Both are one line naming the file."""
    ds = copy_of(dataset, tmp_path)
    points = ds / "shard-00001" / "points.parquet"
    t = pq.read_table(points)
    _rewrite(points, t.take(pa.array(range(t.num_rows - 1, -1, -1))))
    with pytest.raises(DatasetError, match=f"{points}: rows not sorted by frame"):
        SimDataset(ds).frame(2)
    ds = copy_of(dataset, tmp_path / "b")
    frames = ds / "shard-00000" / "detections.parquet"
    t = pq.read_table(frames)
    _rewrite(frames, t.set_column(t.schema.get_field_index("frame"), "frame",
                                  pa.array(t.column("frame").to_numpy() + 2, t.schema.field("frame").type)))
    with pytest.raises(DatasetError, match=rf"{frames}: rows of frame \d, outside this shard's frames 0-1"):
        SimDataset(ds).frame(0, labels=False)


def test_a_person_dropped_from_a_rewritten_shard_is_named(dataset, tmp_path):
    """persons.parquet and views.parquet both rewritten without one person: the frame would
    read one person fewer than frames.num_people records."""
    import pyarrow.compute as pc

    ds = copy_of(dataset, tmp_path)
    d = ds / "shard-00000"
    for name in ("persons", "views"):
        t = pq.read_table(d / f"{name}.parquet")
        _rewrite(d / f"{name}.parquet", t.filter(pc.invert(pc.and_(pc.equal(t["frame"], 0), pc.equal(t["person"], 0)))))
    with pytest.raises(DatasetError, match=r"persons.parquet: frame 0 has 1 persons, frames.parquet says 2"):
        SimDataset(ds).frame(0)
    assert len(SimDataset(ds).frame(1).person_ids) == 2


def test_a_lost_detections_table_is_missing_not_an_old_dataset(dataset, tmp_path, capsys):
    """detections.parquet is optional for datasets written before it existed; one lost from a
    shard whose checksums list it is named, not read as 'no detection lists'."""
    ds = copy_of(dataset, tmp_path)
    lost = ds / "shard-00001" / "detections.parquet"
    lost.unlink()
    with pytest.raises(DatasetError, match=f"{lost}: missing"):
        SimDataset(ds).frame(2, labels=False)
    assert SimDataset(ds).frame(0, labels=False).detections is not None
    assert any(l.endswith(f"{lost}: missing") for l in verify_lines(capsys, ds))


def test_verify_counts_the_shards_tables_only(dataset, tmp_path, capsys):
    from sim.verify import main

    ds = copy_of(dataset, tmp_path)
    (ds / "shard-00005.tmp").mkdir()                       # a leftover of a killed writer
    (ds / "shard-00005.tmp" / "points.parquet").write_bytes(b"x")
    main([str(ds)])
    assert only_line(capsys.readouterr().out) == f"ok: {ds} ({2 * len(shards.TABLES)} table files, checksums match)"


def test_flipped_points_without_verify_fail_the_page_checksum(dataset, tmp_path):
    ds = copy_of(dataset, tmp_path)
    bad = ds / "shard-00001" / "points.parquet"
    flip(bad)
    with pytest.raises(DatasetError, match=f"{bad}: corrupt Parquet"):
        SimDataset(ds).frame(2, labels=False)


@pytest.mark.parametrize("labels", [True, False])
@pytest.mark.parametrize("keep", [0.5, 0.0])
def test_truncated_points_name_the_file(labels, keep, dataset, tmp_path, capsys):
    ds = copy_of(dataset, tmp_path)
    bad = ds / "shard-00000" / "points.parquet"
    bad.write_bytes(bad.read_bytes()[:int(bad.stat().st_size * keep)])
    with pytest.raises(DatasetError, match=str(bad)) as e:
        SimDataset(ds).frame(1, labels=labels)
    assert "\n" not in str(e.value)
    assert verify_lines(capsys, ds) == [f"{bad}: content changed (its sha256 differs from the recorded one)"]


def test_missing_table_and_missing_shard(dataset, tmp_path, capsys):
    ds = copy_of(dataset, tmp_path)
    (ds / "shard-00000" / "views.parquet").unlink()
    shutil.rmtree(ds / "shard-00001")
    lines = verify_lines(capsys, ds)
    assert lines == [f"{ds / 'shard-00000' / 'views.parquet'}: missing",
                     f"{ds / 'shard-00001'}: shard missing (frames 2-3)"]
    with pytest.raises(DatasetError, match="views.parquet: missing"):
        SimDataset(ds).frame(0)
    with pytest.raises(DatasetError, match="shard-00001: shard missing"):
        SimDataset(ds).frame(3)


def _rewrite(path: Path, table: pa.Table) -> None:
    pq.write_table(table, path)


def _drop_column(t: pa.Table) -> pa.Table:
    return t.drop_columns(["box_cx"])


def _short_joints(t: pa.Table) -> pa.Table:
    flat = t.column("joints15").combine_chunks().flatten().to_numpy().reshape(-1, 45)[:, :44]
    col = pa.FixedSizeListArray.from_arrays(pa.array(flat.reshape(-1), pa.float32()), 44)
    return t.set_column(t.schema.get_field_index("joints15"), "joints15", col)


def _float64_box(t: pa.Table) -> pa.Table:
    i = t.schema.get_field_index("box_l")
    return t.set_column(i, "box_l", t.column("box_l").cast(pa.float64()))


@pytest.mark.parametrize("change, what", [(_drop_column, "column 'box_cx' missing"),
                                          (_short_joints, "column 'joints15' has type"),
                                          (_float64_box, "column 'box_l' has type double")])
def test_schema_faults_name_file_and_column(change, what, dataset, tmp_path, capsys):
    ds = copy_of(dataset, tmp_path)
    path = ds / "shard-00000" / "persons.parquet"
    t = pq.read_table(path)
    _rewrite(path, change(t).replace_schema_metadata(t.schema.metadata))
    with pytest.raises(DatasetError, match=f"{path}: {what}"):
        SimDataset(ds).frame(0)
    assert verify_lines(capsys, ds) == [f"{path}: content changed (its sha256 differs from the recorded one)"]
    # a dataset without recorded checksums (an older writer): the schema check still names it
    meta = json.loads((ds / "meta.json").read_text())
    del meta["checksums"]
    shards.write_meta(ds / "meta.json", meta)
    (ds / "shard-00000" / shards.CHECKSUMS).unlink()
    lines = verify_lines(capsys, ds)
    assert f"{path}: {what}" in " ".join(lines)


def _meta_fault(ds: Path, fault: str) -> None:
    path = ds / "meta.json"
    meta = json.loads(path.read_text())
    if fault == "binary":
        path.write_bytes(bytes(range(256)))
    elif fault == "truncated":
        path.write_text(path.read_text()[:300])
    elif fault == "list":
        path.write_text("[]")
    elif fault == "digit":  # still valid JSON: only the digest sees it
        path.write_text(path.read_text().replace('"num_frames": 4', '"num_frames": 5'))
    elif fault == "missing":
        path.unlink()
    else:
        if fault == "no_rig":
            del meta["rig"]
        elif fault == "no_num_frames":
            del meta["num_frames"]
        elif fault == "frames_text":
            meta["num_frames"] = "four"
        elif fault == "shard_frames_zero":
            meta["shard_frames"] = 0
        elif fault == "rig_malformed":
            meta["rig"]["cameras"] = [{"name": "c0"}]
        elif fault == "schema_99":
            meta["schema_version"] = 99
        elif fault == "nan_K":
            meta["rig"]["cameras"][1]["K"][0][0] = float("nan")
        elif fault == "R_scaled":
            meta["rig"]["cameras"][0]["R"] = (2 * np.asarray(meta["rig"]["cameras"][0]["R"])).tolist()
        elif fault == "lidar_pose_inf":
            meta["rig"]["lidars"][0]["pose"][0][3] = float("inf")
        shards.write_meta(path, meta)  # consistent digest: the key check itself must catch it


@pytest.mark.parametrize("fault, what", [
    ("binary", "not UTF-8"), ("truncated", "corrupt JSON"), ("list", "expected a JSON object"),
    ("digit", "meta_sha256"), ("missing", "not found"), ("no_rig", "missing key 'rig'"),
    ("no_num_frames", "missing key 'num_frames'"), ("frames_text", "num_frames: expected an integer"),
    ("shard_frames_zero", "shard_frames: expected an integer >= 1"), ("rig_malformed", "rig: malformed"),
    ("schema_99", "schema_version 99"), ("nan_K", r"rig.cameras\[1\].K: holds NaN or infinite values"),
    ("R_scaled", r"rig.cameras\[0\].R: not a rotation matrix"), ("lidar_pose_inf", r"rig.lidars\[0\].pose: expected a finite"),
])
def test_meta_json_faults_name_the_file(fault, what, dataset, tmp_path, capsys):
    ds = copy_of(dataset, tmp_path)
    _meta_fault(ds, fault)
    meta = ds / "meta.json"
    with pytest.raises(DatasetError, match=f"{meta}: .*{what}") as e:
        SimDataset(ds)
    assert "\n" not in str(e.value)
    lines = verify_lines(capsys, ds)
    assert len(lines) == 1 and lines[0].startswith(f"{meta}: ") and re.search(what, lines[0])


def test_damaged_manifest_is_reported(dataset, tmp_path, capsys):
    ds = copy_of(dataset, tmp_path)
    manifest = ds / "shard-00001" / shards.CHECKSUMS
    manifest.write_text("{ not json")
    assert verify_lines(capsys, ds) == [f"{manifest}: unreadable or not JSON (JSONDecodeError)"]


def test_undecodable_png_names_images_parquet(dataset, tmp_path):
    ds = copy_of(dataset, tmp_path)
    path = ds / "shard-00000" / "images.parquet"
    t = pq.read_table(path)
    blobs = pa.array([b"\x89PNG broken"] * t.num_rows, pa.binary())
    pq.write_table(t.set_column(t.schema.get_field_index("rgb_png"), "rgb_png", blobs), path)
    with pytest.raises(DatasetError, match=f"{path}: frame 0 view 0: rgb_png is not a readable PNG"):
        SimDataset(ds).frame(0).images()


def test_verify_of_a_path_that_is_not_a_folder(tmp_path, capsys):
    from sim.verify import main

    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "nothing")])
    assert e.value.code == 2 and str(tmp_path / "nothing") in only_line(capsys.readouterr().err)


# --- end to end, in subprocesses ----------------------------------------------------------------
def _cmd(args, cwd):
    env = dict(os.environ, PYOPENGL_PLATFORM="egl", PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args, key", [
    (["lidar.rate_hz=1e13"], "lidar.rate_hz"),
    (["out=/proc"], "/proc"),
    (["frames=1000000000"], "frames"),
])
def test_cli_end_to_end_one_line_exit_2_and_no_litter(args, key, tmp_path):
    out = tmp_path / "ds"
    r = _cmd(["-m", "sim", *FAST, f"out={out}", *args], tmp_path)
    assert r.returncode == 2, r.stderr[-2000:]
    line = only_line(r.stderr)
    assert line.startswith(("config error: ", "error: ")) and key in line
    assert listing(tmp_path) == [], "nothing written: no dataset, no Hydra outputs/ folder"


def test_cli_existing_dataset_of_another_seed_end_to_end(dataset, tmp_path):
    ds = copy_of(dataset, tmp_path)
    before = listing(ds)
    r = _cmd(["-m", "sim", *FAST, f"out={ds}"], tmp_path)
    assert r.returncode == 2 and "already holds a dataset" in only_line(r.stderr)
    assert listing(ds) == before and sorted(p.name for p in tmp_path.iterdir()) == ["copy"]


def test_verify_end_to_end(dataset, tmp_path):
    ds = copy_of(dataset, tmp_path)
    bad = ds / "shard-00000" / "points.parquet"
    flip(bad)
    r = _cmd(["-m", "sim.verify", str(ds)], tmp_path)
    assert r.returncode == 1 and only_line(r.stdout) == f"{bad}: content changed (its sha256 differs from the recorded one)"


def test_stage_bad_params_end_to_end(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_bytes(b"splits: {a: {frames: 3}}\n")
    r = _cmd(["-m", "sim.stage", "--params", str(params), "--out-root", str(tmp_path / "data")], tmp_path)
    assert r.returncode == 2 and "splits.a" in only_line(r.stderr)
    assert not (tmp_path / "data").exists()


def _frame_rows_reversed(t: pa.Table, frame: int) -> pa.Table:
    """`t` with the rows of `frame` in reverse order (still sorted by frame)."""
    rows = np.flatnonzero(t.column("frame").to_numpy() == frame)
    order = np.arange(t.num_rows)
    order[rows] = rows[::-1]
    return t.take(pa.array(order))


def _set_column(t: pa.Table, name: str, values) -> pa.Table:
    i = t.schema.get_field_index(name)
    return t.set_column(i, t.schema.field(i), pa.array(values, t.schema.field(i).type))


def test_rows_of_a_frame_in_another_order_are_refused_not_paired_wrongly(dataset, tmp_path):
    """views.parquet and images.parquet are sliced by position into (person, view) and view: a
    table rewritten in another order gave each person's detections, or each image, to the wrong
    camera, silently (190 mm instead of 38 in an audit). Refused naming the file and frame."""
    ds = copy_of(dataset, tmp_path)
    views = ds / "shard-00000" / "views.parquet"
    _rewrite(views, _frame_rows_reversed(pq.read_table(views), 1))
    with pytest.raises(DatasetError, match=f"{views}: frame 1: rows not in \\(person, view\\) order"):
        SimDataset(ds).frame(1)
    SimDataset(ds).frame(0)                     # the frames left in order still read
    images = ds / "shard-00000" / "images.parquet"
    t = pq.read_table(images)
    _rewrite(images, _frame_rows_reversed(t, 0))
    with pytest.raises(DatasetError, match=f"{images}: frame 0: views \\[4, 3, 2, 1, 0\\] stored"):
        SimDataset(ds).frame(0, labels=False).images()
    keep = ~((t.column("frame").to_numpy() == 0) & (t.column("view").to_numpy() == 1))
    _rewrite(images, t.filter(pa.array(keep)))        # an image lost: the next would take its camera
    with pytest.raises(DatasetError, match=f"{images}: frame 0: views \\[0, 2, 3, 4\\] stored, expected one image "
                                           "for each of the rig's 5 cameras"):
        SimDataset(ds).frame(0).images()
    dets = ds / "shard-00000" / "detections.parquet"
    t = pq.read_table(dets)
    _rewrite(dets, _set_column(t, "view", np.where(t.column("frame").to_numpy() == 1, 7, t.column("view").to_numpy())))
    with pytest.raises(DatasetError, match=f"{dets}: frame 1: view 7 of a rig with 5 cameras"):
        SimDataset(ds).frame(1, labels=False)


def test_a_nan_box_and_lost_points_are_named(dataset, tmp_path):
    ds = copy_of(dataset, tmp_path)
    persons = ds / "shard-00000" / "persons.parquet"
    t = pq.read_table(persons)
    cx = t.column("box_cx").to_numpy().copy()
    cx[t.column("frame").to_numpy() == 1] = np.nan
    _rewrite(persons, _set_column(t, "box_cx", cx))
    person = int(t.column("person").to_numpy()[t.column("frame").to_numpy() == 1][0])
    with pytest.raises(DatasetError, match=f"{persons}: frame 1 person {person}: box_cx is not finite"):
        SimDataset(ds).frame(1)
    points = ds / "shard-00000" / "points.parquet"
    t = pq.read_table(points)
    stated = int((t.column("frame").to_numpy() == 0).sum())
    _rewrite(points, t.filter(pa.array(t.column("frame").to_numpy() != 0)))   # not an empty scene
    for labels in (True, False):
        with pytest.raises(DatasetError, match=f"{points}: frame 0 has 0 points, frames.parquet says {stated}"):
            SimDataset(ds).frame(0, labels=labels)


def test_points_with_nan_coordinates_are_dropped_with_a_warning(dataset, tmp_path):
    """The simulator writes none; an edited or imported shard may: dropped, said, every per-point
    array kept in step (the LiCamPose reader and the detector do the same)."""
    ds = copy_of(dataset, tmp_path)
    points = ds / "shard-00000" / "points.parquet"
    t = pq.read_table(points)
    x = t.column("x").to_numpy().copy()
    rows = np.flatnonzero(t.column("frame").to_numpy() == 1)
    x[rows[::10]] = np.nan
    x[np.flatnonzero(t.column("frame").to_numpy() == 0)[0]] = np.inf
    _rewrite(points, _set_column(t, "x", x))
    whole = SimDataset(dataset).frame(1)
    reader = SimDataset(ds)
    with pytest.warns(RuntimeWarning, match=f"{points}: frame 1: dropped {len(rows[::10])} of {len(rows)} points "
                                            "with non-finite coordinates"):
        fr = reader.frame(1)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")       # said once a shard: a damaged shard does not flood a training run
        assert len(reader.frame(0).points) == len(SimDataset(dataset).frame(0).points) - 1
    keep = np.ones(len(rows), bool)
    keep[::10] = False
    assert np.isfinite(fr.points).all() and np.array_equal(fr.points, whole.points[keep])
    for name in ("point_lidar", "point_intensity", "point_person", "point_part"):
        assert np.array_equal(getattr(fr, name), getattr(whole, name)[keep])
    lidar = t.column("lidar").to_numpy().copy()
    lidar[rows[0]] = 9
    _rewrite(points, _set_column(t, "lidar", lidar))
    with pytest.raises(DatasetError, match=f"{points}: frame 1: points of LiDAR 9, the rig in meta.json lists"):
        SimDataset(ds).frame(1, labels=False)
