"""Generation is a pure function of (config, seed, frame index): resumed, killed (kill -9) and
multi-worker runs write byte-identical files to one uninterrupted single-worker run.

Every run is a fresh `python -m sim` process: in-process caches (the worker's FrameSimulator)
would hide state that depends on which frame a process simulates first (issue 13: the ray-casting
proxy was built from that frame)."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sim import shards

ROOT = Path(__file__).resolve().parents[1]
FRAMES = 24  # one frame per shard: a kill -9 lands between (or inside) shard writes
BASE = ["rig=panoptic", "rig.num_people=2", f"frames={FRAMES}", "output.shard_frames=1",
        "output.progress=false", "lidar.integration_s=0.05", "seed=3"]
NO_IMAGES = BASE + ["render=none"]
# tiny images (96 x 54): the renderer's output must be as reproducible as the LiDAR's
IMAGES = [o.replace(f"frames={FRAMES}", "frames=4") for o in BASE] + ["render.scale=0.05"]


def sim_env() -> dict:
    env = dict(os.environ, PYOPENGL_PLATFORM="egl", PYTHONPATH=str(ROOT))
    return env


def sim_cmd(overrides, out) -> list[str]:
    return [sys.executable, "-m", "sim", *overrides, f"out={out}"]


def run_sim(overrides, out, cwd) -> str:
    r = subprocess.run(sim_cmd(overrides, out), cwd=cwd, env=sim_env(), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout + r.stderr


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def assert_identical(a: Path, b: Path) -> None:
    ta, tb = tree_bytes(a), tree_bytes(b)
    assert sorted(ta) == sorted(tb)
    differ = [k for k in ta if ta[k] != tb[k]]
    assert not differ, f"files differ: {differ}"


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("resume")


@pytest.fixture(scope="module")
def reference(work):
    out = work / "ref"
    run_sim(NO_IMAGES, out, work)
    assert len(list(out.glob("shard-*"))) == FRAMES
    return out


def test_resume_after_deleting_shards_is_byte_identical(reference, work):
    out = work / "resumed"
    shutil.copytree(reference, out)
    for s in (2, 3, 17):
        shutil.rmtree(out / f"shard-{s:05d}")
    run_sim(NO_IMAGES, out, work)
    assert_identical(reference, out)


def test_two_workers_write_the_same_files_as_one(reference, work):
    out = work / "two_workers"
    run_sim(NO_IMAGES + ["output.workers=2"], out, work)
    assert_identical(reference, out)


def test_kill_9_then_resume_is_byte_identical(reference, work):
    out = work / "killed"
    proc = subprocess.Popen(sim_cmd(NO_IMAGES, out), cwd=work, env=sim_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        while not (out / "shard-00001").exists():
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    done = sorted(p.name for p in out.glob("shard-*") if not p.name.endswith(".tmp"))
    assert len(done) < FRAMES, "killed after the last shard: the test did not interrupt the run"
    for name in done:  # complete shards only: every table and the manifest are there
        assert sorted(p.name for p in (out / name).iterdir()) == \
            sorted([f"{t}.parquet" for t in shards.TABLES] + [shards.CHECKSUMS])
    run_sim(NO_IMAGES, out, work)
    assert_identical(reference, out)


def test_rendered_images_resume_and_two_workers_identical(work):
    ref, resumed, two = work / "img_ref", work / "img_resumed", work / "img_two"
    logs = [run_sim(IMAGES, ref, work)]
    shutil.copytree(ref, resumed)
    shutil.rmtree(resumed / "shard-00002")
    logs.append(run_sim(IMAGES, resumed, work))
    logs.append(run_sim(IMAGES + ["output.workers=2"], two, work))
    assert_identical(ref, resumed)
    assert_identical(ref, two)
    # the GL contexts are freed before the interpreter tears down (sim.generate._release_simulators),
    # not by garbage collection at exit, where PyOpenGL logged one error line per clean-up call
    assert not [log for log in logs if "Platform import failed" in log]


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited (nobody reaps it in some containers)


def test_kill_9_of_a_parallel_run_leaves_no_worker_and_no_new_shard(work):
    out = work / "killed_parallel"
    shm_before = set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()
    # Far more frames than a kill needs: once warm, a worker writes a no-image shard in a few ms on a
    # fast machine, and one warm worker can write every other shard of a short run while the other is
    # still starting (CI once saw all 24 shards done before the kill).
    frames = 2000
    overrides = [o.replace(f"frames={FRAMES}", f"frames={frames}") for o in NO_IMAGES]
    proc = subprocess.Popen(sim_cmd(overrides + ["output.workers=2"], out), cwd=work, env=sim_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def complete_shards() -> list[str]:
        return [n for n in (os.listdir(out) if out.is_dir() else [])
                if n.startswith("shard-") and not n.endswith(".tmp")]

    deadline = time.monotonic() + 180
    try:
        while len(complete_shards()) < 2:
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        kids = _children(proc.pid)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert len(kids) >= 2, "expected the worker processes"
    t0 = time.monotonic()
    while any(_alive(k) for k in kids) and time.monotonic() - t0 < 5:
        time.sleep(0.05)
    assert not [k for k in kids if _alive(k)], "workers outlived their killed parent"
    shards_then = sorted(p.name for p in out.iterdir())
    assert len(complete_shards()) < frames
    time.sleep(1.0)
    assert sorted(p.name for p in out.iterdir()) == shards_then, "a shard appeared after the kill"
    shm_after = set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()
    assert not [n for n in shm_after - shm_before if "joblib" in n or "loky" in n or n.startswith("sem.mp")]
