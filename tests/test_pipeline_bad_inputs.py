"""Bad-input corpus of the pipeline's command-line entry points (issue 13).

Every case runs a command's `main([...])` in-process on a tiny synthetic input built in tmp_path and
asserts what a user relies on: exit status 2, exactly one stderr line `error: ...` that names the
file or key at fault, no traceback, and nothing written or changed in tmp_path (outputs requested
on the command line included). A few cases run as real subprocesses to prove the same end to end.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from pipeline.analysis.detect_errors import main as analysis_main
from pipeline.detect.__main__ import main as detect_main
from pipeline.detect.bench import main as detect_bench_main
from pipeline.detect.stage import main as detect_stage_main
from pipeline.pose.estimator import PoseEstimator
from pipeline.pose.infer import main as infer_main
from pipeline.pose.nets import PoseModelConfig
from pipeline.pose.stage import main as pose_stage_main
from pipeline.pose.train import save_checkpoint
from pipeline.pose.volume import CubeConfig
from tests.simdata import tiny_dataset  # noqa: F401  (session fixture: a tiny simulated dataset)

ROOT = Path(__file__).resolve().parents[1]

# --- tiny inputs --------------------------------------------------------------------------------
PLY_HEAD = "ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
GOOD_ROWS = "0 0 1\n0.1 0 1.2\n"


def write(path: Path, text: str | bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def cloud(tmp, text, name="c.ply"):
    return str(write(tmp / name, text))


def good_cloud(tmp, name="c.ply"):
    return cloud(tmp, PLY_HEAD.format(n=2) + GOOD_ROWS, name)


DETECT_SMALL = {"x_range": [-4.0, 4.0], "y_range": [-4.0, 4.0], "pfn_channels": 4,
                "backbone_channels": [4, 4], "head_channels": 4, "refiner": {"enabled": False}}


def detector_ckpt(tmp, name="det.pt") -> str:
    from pipeline.detect import DetectorConfig, build_model

    cfg = DetectorConfig.from_dict(DETECT_SMALL)
    path = tmp / name
    torch.save({"model": build_model(cfg).state_dict(), "config": cfg.to_dict()}, path)
    return str(path)


def pose_ckpt(tmp, name="fused.pt", grid=8, modality="fused") -> str:
    torch.manual_seed(0)
    est = PoseEstimator(PoseModelConfig(name="fast", width=4, modality=modality), CubeConfig(grid=grid))
    path = tmp / name
    path.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(path, est, None, 0, [])
    return str(path)


def truncated(tmp, source: str, name: str) -> str:
    data = Path(source).read_bytes()
    return str(write(tmp / name, data[: len(data) // 2]))


def calibration(n_cams=3, **override) -> dict:
    cams = {}
    for c in range(n_cams):
        a = 2 * np.pi * c / n_cams
        R = np.array([[np.sin(a), -np.cos(a), 0], [0, 0, -1], [np.cos(a), np.sin(a), 0]])
        cams[str(c)] = {"R": R.tolist(), "T": [0.0, 1.0, 8.0], "fx": 1200.0, "fy": 1200.0, "cx": 1024.0,
                        "cy": 768.0, "k": [[0], [0], [0]], "p": [[0], [0]]}
    for key, value in override.items():
        cams["0"][key] = value
    return cams


def basketball(tmp, n_cams=3, pose_views=(0, 1, 2), calib=None, frames=(0,)) -> str:
    """A tiny BasketBall-layout folder: one person with a cloud and 2D poses in `pose_views`."""
    root = tmp / "bb"
    write(root / "calibration.json", json.dumps(calib if calib is not None else calibration(n_cams)))
    pose = [[1000.0 + j, 700.0 + 10 * j, 0.9] for j in range(15)]
    for t in frames:
        write(root / "points_ped" / f"{t:06d}_001.ply", PLY_HEAD.format(n=2) + GOOD_ROWS)
        for v in pose_views:
            write(root / "pose_2d_ped" / f"camera_{v}" / f"{t:06d}_001.json", json.dumps(pose))
    return str(root)


def params(tmp, section: str, values, name="params.yaml") -> str:
    return str(write(tmp / name, yaml.safe_dump({section: values})))


def pose_params(tmp, **extra) -> str:
    values = {"model": "fast", "width": 4, "variants": ["fused"], "cube": {"grid": 8},
              "out_dir": str(tmp / "pose"), "test_data": str(tmp / "no_test"), "train_data": str(tmp / "no_train"),
              "metrics": str(tmp / "m" / "pose.json"), "per_joint_csv": str(tmp / "m" / "pj.csv")}
    values.update(extra)
    return params(tmp, "pose", values)


def sim_copy(tmp, tiny) -> str:
    dst = tmp / "ds"
    shutil.copytree(tiny, dst)
    return str(dst)


def snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


# --- the corpus: name -> builder(tmp, tiny) -> (main, argv, substrings the one line must hold) ---
D, DS, DB, PS, INF = detect_main, detect_stage_main, detect_bench_main, pose_stage_main, infer_main
OUT = ["--json"]
CASES = {
    # cloud readers through `python -m pipeline.detect`
    "cloud_missing": lambda t, s: (D, [str(t / "none.ply")], ["none.ply", "no such file"]),
    "cloud_suffix": lambda t, s: (D, [cloud(t, "1 2 3\n", "c.xyz")], ["c.xyz", "unsupported"]),
    "ply_empty_file": lambda t, s: (D, [cloud(t, "")], ["c.ply", "end_header"]),
    "ply_nameless_property": lambda t, s: (D, [cloud(t, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float\n"
                                                       "end_header\n1\n")], ["c.ply", "property"]),
    "ply_bare_element": lambda t, s: (D, [cloud(t, "ply\nformat ascii 1.0\nelement\nend_header\n")], ["c.ply", "element"]),
    "ply_element_count_text": lambda t, s: (D, [cloud(t, PLY_HEAD.format(n="many") + GOOD_ROWS)], ["c.ply", "count"]),
    "ply_declares_100_holds_2": lambda t, s: (D, [cloud(t, PLY_HEAD.format(n=100) + GOOD_ROWS)],
                                             ["c.ply", "100 vertices", "holds 2"]),
    "ply_binary_truncated": lambda t, s: (D, [cloud(t, PLY_HEAD.replace("ascii", "binary_little_endian").format(n=100).encode()
                                                    + b"\0" * 20)], ["c.ply", "truncated"]),
    "ply_not_numbers": lambda t, s: (D, [cloud(t, PLY_HEAD.format(n=2) + "0 0 x\n1 2 3\n")], ["c.ply", "not numbers"]),
    "ply_no_z": lambda t, s: (D, [cloud(t, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                                        "property float y\nend_header\n1 2\n")], ["c.ply", "'z'"]),
    "ply_unknown_type": lambda t, s: (D, [cloud(t, PLY_HEAD.replace("float z", "float16 z").format(n=2) + GOOD_ROWS)],
                                      ["c.ply", "float16"]),
    "ply_list_in_vertex": lambda t, s: (D, [cloud(t, PLY_HEAD.replace("end_header", "property list uchar int idx\nend_header")
                                                  .format(n=2) + GOOD_ROWS)], ["c.ply", "list"]),
    "ply_unknown_format": lambda t, s: (D, [cloud(t, PLY_HEAD.replace("ascii", "utf8").format(n=2) + GOOD_ROWS)],
                                        ["c.ply", "utf8"]),
    "ply_not_ply": lambda t, s: (D, [cloud(t, "plyx\nend_header\n")], ["c.ply", "not a PLY"]),
    "ply_property_before_element": lambda t, s: (D, [cloud(t, "ply\nformat ascii 1.0\nproperty float x\nend_header\n")],
                                                 ["c.ply", "before any element"]),
    "ply_duplicate_property": lambda t, s: (D, [cloud(t, PLY_HEAD.replace("float z", "float x").format(n=2) + GOOD_ROWS)],
                                            ["c.ply", "'x' declared twice"]),
    "ply_no_vertex_element": lambda t, s: (D, [cloud(t, "ply\nformat ascii 1.0\nelement face 0\nend_header\n")],
                                           ["c.ply", "vertex"]),
    "pcd_no_fields": lambda t, s: (D, [cloud(t, "SIZE 4\nTYPE F\nPOINTS 1\nDATA ascii\n1\n", "c.pcd")], ["c.pcd", "FIELDS"]),
    "pcd_rows_missing": lambda t, s: (D, [cloud(t, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 5\nDATA ascii\n1 2 3\n",
                                                "c.pcd")], ["c.pcd", "declares 5 points"]),
    "pcd_binary_truncated": lambda t, s: (D, [cloud(t, b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 9\nDATA binary\n\0",
                                                    "c.pcd")], ["c.pcd", "truncated"]),
    "pcd_compressed": lambda t, s: (D, [cloud(t, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA binary_compressed\n",
                                              "c.pcd")], ["c.pcd", "binary_compressed"]),
    "pcd_bad_type": lambda t, s: (D, [cloud(t, "FIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n",
                                            "c.pcd")], ["c.pcd", "field type"]),
    "pcd_non_ascii_body": lambda t, s: (D, [cloud(t, b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n\xff\xfe\n",
                                                  "c.pcd")], ["c.pcd", "non-ASCII"]),
    "pcd_length_mismatch": lambda t, s: (D, [cloud(t, "FIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n",
                                                   "c.pcd")], ["c.pcd", "SIZE"]),
    # detect options and checkpoints
    "detect_pp_without_checkpoint": lambda t, s: (D, [good_cloud(t), "--method", "pointpillars"], ["--checkpoint"]),
    "detect_ckpt_missing": lambda t, s: (D, [good_cloud(t), "--method", "pointpillars", "--checkpoint", str(t / "no.pt")],
                                         ["no.pt", "not found"]),
    "detect_ckpt_empty": lambda t, s: (D, [good_cloud(t), "--method", "pointpillars", "--checkpoint",
                                           str(write(t / "e.pt", b""))], ["e.pt", "empty"]),
    "detect_ckpt_truncated": lambda t, s: (D, [good_cloud(t), "--method", "pointpillars", "--checkpoint",
                                               truncated(t, detector_ckpt(t), "half.pt")],
                                              ["half.pt", "a truncated or damaged detector checkpoint"]),
    "detect_ckpt_text": lambda t, s: (D, [good_cloud(t), "--method", "pointpillars", "--checkpoint",
                                          str(write(t / "notes.pt", "hello\n"))],
                                         ["notes.pt", "not a detector checkpoint (6 bytes that do not start as a torch.save file)"]),
    "detect_ckpt_pose_kind": lambda t, s: (D, [good_cloud(t), "--method", "pointpillars", "--checkpoint", pose_ckpt(t)],
                                           ["fused.pt", "not a detector checkpoint"]),
    "detect_ckpt_folder": lambda t, s: (D, [good_cloud(t), "--method", "pointpillars", "--checkpoint", str(t)],
                                        [str(t), "folder"]),
    "detect_range_reversed": lambda t, s: (D, [good_cloud(t), "--range", "5", "-5", "-5", "5"], ["detect.x_range"]),
    "detect_range_nan": lambda t, s: (D, [good_cloud(t), "--range", "nan", "5", "-5", "5"], ["detect.x_range"]),
    "detect_range_huge": lambda t, s: (D, [good_cloud(t), "--range", "-1000000", "1000000", "-5", "5"], ["x_range", "too large"]),
    "detect_score_threshold": lambda t, s: (D, [good_cloud(t), "--score-threshold", "1.5"], ["detect.score_threshold"]),
    "detect_json_is_folder": lambda t, s: (D, [good_cloud(t), "--json", str(t)], ["--json", "folder"]),
    "detect_json_under_file": lambda t, s: (D, [good_cloud(t), "--json", str(t / "c.ply" / "o.json")], ["--json", "is a file"]),
    "detect_bench_ckpt_missing": lambda t, s: (DB, ["--checkpoint", str(t / "no.pt"), "--repeats", "1"], ["no.pt"]),
    # detect stage (DVC)
    "dstage_params_missing": lambda t, s: (DS, ["eval", "--params", str(t / "none.yaml")], ["none.yaml"]),
    "dstage_params_yaml": lambda t, s: (DS, ["eval", "--params", str(write(t / "p.yaml", "detect: [1, 2\n"))], ["p.yaml"]),
    "dstage_params_list": lambda t, s: (DS, ["eval", "--params", str(write(t / "p.yaml", "- 1\n"))], ["p.yaml", "mapping"]),
    "dstage_detect_not_mapping": lambda t, s: (DS, ["eval", "--params", params(t, "detect", 3)], ["params.yaml", "detect"]),
    "dstage_unknown_key": lambda t, s: (DS, ["eval", "--params", params(t, "detect", {"pilar_size": 0.2})], ["detect.pilar_size"]),
    "dstage_bad_value": lambda t, s: (DS, ["eval", "--params", params(t, "detect", {"pillar_size": 5})], ["detect.pillar_size"]),
    "dstage_wrong_type": lambda t, s: (DS, ["eval", "--params", params(t, "detect", {"x_range": "wide"})], ["detect"]),
    "dstage_cluster_not_mapping": lambda t, s: (DS, ["eval", "--params", params(t, "detect", {"cluster": 1})],
                                                ["detect.cluster"]),
    "dstage_eval_ckpt_missing": lambda t, s: (DS, ["eval", "--params", params(t, "detect", DETECT_SMALL), "--test",
                                                   sim_copy(t, s), "--checkpoint", str(t / "no.pt"), "--metrics",
                                                   str(t / "m.json"), "--pr", str(t / "pr.csv")], ["no.pt"]),
    "dstage_eval_ckpt_truncated": lambda t, s: (DS, ["eval", "--params", params(t, "detect", DETECT_SMALL), "--test",
                                                     sim_copy(t, s), "--checkpoint", truncated(t, detector_ckpt(t), "h.pt"),
                                                     "--metrics", str(t / "m.json"), "--pr", str(t / "pr.csv")], ["h.pt"]),
    "dstage_eval_test_missing": lambda t, s: (DS, ["eval", "--params", params(t, "detect", DETECT_SMALL), "--test",
                                                   str(t / "no_test"), "--checkpoint", detector_ckpt(t), "--metrics",
                                                   str(t / "m.json"), "--pr", str(t / "pr.csv")], ["no_test"]),
    "dstage_eval_metrics_folder": lambda t, s: (DS, ["eval", "--params", params(t, "detect", DETECT_SMALL), "--metrics",
                                                     str(t)], ["--metrics", "folder"]),
    "dstage_train_missing": lambda t, s: (DS, ["train", "--params", params(t, "detect", DETECT_SMALL), "--train",
                                               str(t / "no_train"), "--out", str(t / "out")], ["no_train"]),
    # pose stage (DVC)
    "pstage_params_missing": lambda t, s: (PS, ["evaluate", "--params", str(t / "none.yaml")], ["none.yaml"]),
    "pstage_params_yaml": lambda t, s: (PS, ["evaluate", "--params", str(write(t / "p.yaml", "pose: {a: [\n"))], ["p.yaml"]),
    "pstage_not_mapping": lambda t, s: (PS, ["evaluate", "--params", params(t, "pose", 3)], ["params.yaml", "pose"]),
    "pstage_unknown_key": lambda t, s: (PS, ["evaluate", "--params", params(t, "pose", {"grid": 8})], ["pose.grid"]),
    "pstage_unknown_nested": lambda t, s: (PS, ["evaluate", "--params", params(t, "pose", {"cube": {"gird": 8}})],
                                           ["pose.cube.gird"]),
    "pstage_bad_nested_value": lambda t, s: (PS, ["evaluate", "--params", params(t, "pose", {"cube": {"grid": 0}})],
                                             ["pose.cube.grid"]),
    "pstage_wrong_type": lambda t, s: (PS, ["evaluate", "--params", params(t, "pose", {"train": {"epochs": "many"}})],
                                       ["pose.train"]),
    "pstage_bad_variant": lambda t, s: (PS, ["evaluate", "--params", params(t, "pose", {"variants": ["rgb"]})],
                                        ["variants"]),
    "pstage_variants_string": lambda t, s: (PS, ["evaluate", "--params", params(t, "pose", {"variants": "fused"})],
                                            ["pose.variants"]),
    "pstage_cube_not_mapping": lambda t, s: (PS, ["evaluate", "--params", params(t, "pose", {"cube": 8})], ["pose.cube"]),
    "pstage_ckpt_missing": lambda t, s: (PS, ["evaluate", "--params", pose_params(t)], ["fused.pt", "not found"]),
    "pstage_ckpt_truncated": lambda t, s: (PS, ["evaluate", "--params", pose_params(t)],
                                           ["fused.pt", "truncated"], truncated(t, pose_ckpt(t / "x"), "pose/fused.pt")),
    "pstage_ckpt_detector_kind": lambda t, s: (PS, ["evaluate", "--params", pose_params(t)], ["fused.pt", "not a pose"],
                                               detector_ckpt(t / "pose", "fused.pt") if (t / "pose").mkdir() is None else 0),
    "pstage_ckpt_other_grid": lambda t, s: (PS, ["evaluate", "--params", pose_params(t)], ["fused.pt", "cube.grid"],
                                            pose_ckpt(t / "pose", grid=16)),
    "pstage_ckpt_other_variant": lambda t, s: (PS, ["evaluate", "--params", pose_params(t)], ["fused.pt", "model.modality"],
                                               pose_ckpt(t / "pose", modality="lidar_only")),
    "pstage_test_missing": lambda t, s: (PS, ["evaluate", "--params", pose_params(t)], ["no_test"], pose_ckpt(t / "pose")),
    "pstage_detector_ckpt_missing": lambda t, s: (PS, ["evaluate", "--params",
                                                       pose_params(t, detector_checkpoint=str(t / "nodet.pt"))],
                                                  ["pose.detector_checkpoint"], pose_ckpt(t / "pose")),
    "pstage_metrics_folder": lambda t, s: (PS, ["evaluate", "--params", pose_params(t, metrics=str(t))], ["pose.metrics"]),
    "pstage_train_missing": lambda t, s: (PS, ["pretrain", "--params", pose_params(t)], ["no_train"]),
    "pstage_out_dir_file": lambda t, s: (PS, ["pretrain", "--params", pose_params(t, out_dir=good_cloud(t))],
                                         ["pose.out_dir"]),
    # pose inference: checkpoints and options
    "infer_ckpt_missing": lambda t, s: (INF, ["--checkpoint", str(t / "no.pt"), "--sim", str(t)], ["no.pt", "not found"]),
    "infer_ckpt_empty": lambda t, s: (INF, ["--checkpoint", str(write(t / "e.pt", b"")), "--sim", str(t)], ["e.pt", "empty"]),
    "infer_ckpt_truncated": lambda t, s: (INF, ["--checkpoint", truncated(t, pose_ckpt(t), "half.pt"), "--sim", str(t)],
                                          ["half.pt", "truncated"]),
    "infer_ckpt_npz": lambda t, s: (INF, ["--checkpoint", _npz(t / "w.pt"), "--sim", str(t)],
                                    ["w.pt", "a zip archive torch.save did not write", "not in a subdirectory: a.npy)"]),
    "infer_ckpt_detector_kind": lambda t, s: (INF, ["--checkpoint", detector_ckpt(t), "--sim", str(t)],
                                              ["det.pt", "not a pose checkpoint"]),
    "infer_ckpt_weights_mismatch": lambda t, s: (INF, ["--checkpoint", str(_mismatched_pose_ckpt(t)), "--sim", str(t)],
                                                 ["bad.pt", "do not load"]),
    "infer_tta_zero": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--sim", str(t), "--tta-views", "0"], ["--tta-views"]),
    "infer_out_folder": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--sim", str(t), "--out", str(t)], ["--out"]),
    "infer_render_under_file": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--sim", str(t), "--render",
                                                   str(Path(pose_ckpt(t)) / "o.png")], ["--render", "is a file"]),
    # pose inference on simulated data
    "infer_sim_missing": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--sim", str(t / "nods")], ["nods", "meta.json"]),
    "infer_sim_frame_99": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--sim", sim_copy(t, s), "--frame", "99",
                                              "--out", str(t / "p.json")], ["--frame 99"]),
    "infer_sim_images_corrupt": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--sim", _corrupt_images(t, s),
                                                    "--render", str(t / "o.png")], ["images.parquet"]),
    # pose inference through the LiCamPose importer
    "lcp_missing_folder": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", str(t / "nolcp")],
                                        ["nolcp", "no such folder"]),
    "lcp_empty_folder": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", _mkdir(t / "empty")],
                                      ["empty", "not a LiCamPose"]),
    "lcp_frame_99": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", basketball(t), "--frame", "99",
                                        "--out", str(t / "p.json")], ["bb", "frame 99 not found"]),
    "lcp_no_frames": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", _no_frames(t)], ["bb", "no frames"]),
    "lcp_fx_nan": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose",
                                      basketball(t, calib=calibration(3, fx=float("nan")))],
                                ["calibration.json", "0.fx"]),
    "lcp_fx_negative": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose",
                                           basketball(t, calib=calibration(3, fx=-5.0))], ["calibration.json", "fx"]),
    "lcp_calib_lacks_R": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose",
                                             basketball(t, calib={"0": {"T": [0, 0, 0], "fx": 1, "fy": 1, "cx": 0, "cy": 0}})],
                                       ["calibration.json", "0.R: missing"]),
    "lcp_calib_R_not_rotation": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose",
                                                    basketball(t, calib=calibration(3, R=np.eye(3).tolist()[:2] + [[0, 0, 3]]))],
                                              ["calibration.json", "0.R: not a rotation"]),
    "lcp_calib_T_short": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose",
                                             basketball(t, calib=calibration(3, T=[1, 2]))], ["calibration.json", "0.T"]),
    "lcp_calib_bad_key": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose",
                                             basketball(t, calib={"left": calibration(1)["0"]})], ["calibration.json", "left"]),
    "lcp_calib_not_json": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", _calib_text(t, "{fx: 1")],
                                        ["calibration.json", "not JSON"]),
    "lcp_calibration_option_missing": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", basketball(t),
                                                          "--calibration", str(t / "cal.json")], ["cal.json", "not found"]),
    "lcp_4_views_3_cameras": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose",
                                                 basketball(t, n_cams=3, pose_views=(0, 1, 2, 3))],
                                           ["camera_3", "does not calibrate"]),
    "lcp_pose_json_bad": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", _bad_pose_json(t)],
                                       ["000000_001.json"]),
    "lcp_person_ply_bad": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", _bad_person_ply(t)],
                                        ["000000_001.ply", "100 vertices"]),
    "lcp_sync_matrix_bad": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", _sync(t, "1 2 3\n")],
                                         ["camera_1.txt", "4x4"]),
    "lcp_sync_matrix_nan": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose",
                                               _sync(t, "\n".join(["nan 0 0 0"] * 4) + "\n")], ["camera_1.txt", "NaN"]),
    "lcp_sync_frame_99": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", _sync(t), "--frame", "99"],
                                       ["sync", "frame 99 not found"]),
    "lcp_sync_uncalibrated_view": lambda t, s: (INF, ["--checkpoint", pose_ckpt(t), "--licampose", _sync(t, views_2d=(1, 2))],
                                                ["pred_2d_folder", "view 2"]),
    # analysis
    "analysis_ckpt_missing": lambda t, s: (analysis_main, ["--data", str(t), "--checkpoint", str(t / "no.pt")], ["no.pt"]),
}


def _npz(path: Path) -> str:
    """A zip archive that torch.save did not write (numpy's), named like a checkpoint."""
    with open(path, "wb") as f:
        np.savez(f, a=np.zeros(3))
    return str(path)


def _mkdir(path: Path) -> str:
    path.mkdir(parents=True, exist_ok=True)
    return str(path)


def _mismatched_pose_ckpt(tmp) -> Path:
    ck = torch.load(pose_ckpt(tmp), weights_only=True)
    ck["model_cfg"]["width"] = 8                  # the saved weights are of width 4
    torch.save(ck, tmp / "bad.pt")
    return tmp / "bad.pt"


def _corrupt_images(tmp, tiny) -> str:
    root = Path(sim_copy(tmp, tiny))
    images = sorted(root.glob("shard-*/images.parquet"))[0]
    images.write_bytes(images.read_bytes()[:100])
    return str(root)


def _no_frames(tmp) -> str:
    root = Path(basketball(tmp))
    shutil.rmtree(root / "points_ped")
    shutil.rmtree(root / "pose_2d_ped")
    (root / "pose_2d_ped").mkdir()
    return str(root)


def _calib_text(tmp, text) -> str:
    root = Path(basketball(tmp))
    (root / "calibration.json").write_text(text)
    return str(root)


def _bad_pose_json(tmp) -> str:
    root = Path(basketball(tmp))
    (root / "pose_2d_ped" / "camera_1" / "000000_001.json").write_text("[[1, 2]]")
    return str(root)


def _bad_person_ply(tmp) -> str:
    root = Path(basketball(tmp))
    (root / "points_ped" / "000000_001.ply").write_text(PLY_HEAD.format(n=100) + GOOD_ROWS)
    return str(root)


def _sync(tmp, matrix: str | None = None, views_2d=(1,)) -> str:
    """A tiny BasketBallSync folder: one view's clip matrix, one person's cloud and 2D prediction."""
    root = tmp / "sync"
    M = np.array([[-0.42934, 0.00003, 1.09523, 14.05667], [-0.01375, 1.56850, -0.00541, -1.25549],
                  [-0.93216, -0.01904, -0.36705, 31.68468], [-0.93030, -0.01901, -0.36632, 31.82117]])
    write(root / "images" / "camera_1.txt", matrix if matrix is not None else "\n".join(
        " ".join(f"{v:.6f}" for v in row) for row in M) + "\n")
    write(root / "points_ped" / "0" / "00000.ply", PLY_HEAD.format(n=2) + GOOD_ROWS)
    for v in views_2d:
        write(root / "pred_2d_folder" / "0" / str(v) / "00000.json",
              json.dumps([[100.0 + j, 100.0, 0.9] for j in range(15)]))
    return str(root)


def _run_case(name, tmp_path, tiny):
    built = CASES[name](tmp_path, tiny)
    main, argv, needles = built[:3]
    return main, argv, needles


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(name, tmp_path, capsys, tiny_dataset):  # noqa: F811
    main, argv, needles = _run_case(name, tmp_path, tiny_dataset)
    before = snapshot(tmp_path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip() and "Warning" not in ln and not ln.startswith(("  ", "warning: "))]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert snapshot(tmp_path) == before          # no output written, no input changed or removed


def test_the_corpus_is_large_enough():
    assert len(CASES) >= 50


ENV = {**os.environ, "PYTHONPATH": str(ROOT), "PYOPENGL_PLATFORM": "egl"}


@pytest.mark.parametrize("module, argv", [
    ("pipeline.detect", ["{tmp}/c.ply"]),
    ("pipeline.pose.infer", ["--checkpoint", "{tmp}/no.pt", "--sim", "{tmp}"]),
    ("pipeline.pose.stage", ["evaluate", "--params", "{tmp}/none.yaml"]),
    ("pipeline.detect.stage", ["eval", "--params", "{tmp}/none.yaml"]),
])
def test_end_to_end_one_line_and_status_2(module, argv, tmp_path):
    write(tmp_path / "c.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float\nend_header\n1\n")
    run = subprocess.run([sys.executable, "-m", module, *[a.format(tmp=tmp_path) for a in argv]],
                         capture_output=True, text=True, cwd=tmp_path, env=ENV, timeout=120)
    assert run.returncode == 2, run.stderr
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(tmp_path) in lines[0], run.stderr


def test_an_unknown_error_keeps_its_traceback(tmp_path, monkeypatch, capsys):
    """Only known (user) errors are folded into one line: a bug elsewhere still shows where it is."""
    import pipeline.io.clouds as clouds

    def broken(path):
        raise KeyError("a bug")
    monkeypatch.setattr(clouds, "_read_ply", broken)
    with pytest.raises(KeyError):
        detect_main([good_cloud(tmp_path)])


def test_a_damaged_training_checkpoint_is_named_on_resume(tmp_path, capsys):
    """detect_train resumes from data/detect/checkpoints/last.pt: a truncated one is one line."""
    ckpt = tmp_path / "out" / "checkpoints" / "last.pt"
    write(ckpt, b"PK\x03\x04 truncated")
    from pipeline.detect import DetectorConfig
    from pipeline.detect.synthetic import synthetic_frame
    from pipeline.detect.train import train_detector
    from sim.errors import UserError

    data = [synthetic_frame(0, i, num_people=2, court=(6, 6), num_points=3000) for i in range(2)]
    with pytest.raises(UserError, match="last.pt"):
        train_detector(data, DetectorConfig.from_dict({**DETECT_SMALL, "epochs": 1}), tmp_path / "out", progress=False)
    assert ckpt.read_bytes() == b"PK\x03\x04 truncated"          # left as it was


@pytest.mark.parametrize("module", ["pipeline.detect.__main__", "pipeline.detect.stage", "pipeline.detect.bench",
                                    "pipeline.bench", "pipeline.pose.infer", "pipeline.pose.stage",
                                    "pipeline.pose.ddp", "pipeline.analysis.detect_errors"])
def test_every_entry_point_has_the_one_top_level_handler(module):
    import importlib

    main = importlib.import_module(module).main
    assert getattr(main, "__wrapped__", None) is not None and main.__module__ == module
    assert main.__code__.co_filename.endswith("sim/errors.py")    # the cli_entry wrapper
