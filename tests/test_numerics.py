"""sim.numerics: the CPU code paths are capped at AVX2 before numpy or PyTorch load, so data and
metrics are the same bytes on every x86-64 machine with AVX2 + FMA; sim.fingerprint checks it."""
import json
import os
import subprocess
import sys
from pathlib import Path

from sim import numerics

ROOT = Path(__file__).resolve().parents[1]


def test_caps_are_set_where_unset_and_never_override_or_run_without_avx2(monkeypatch, tmp_path):
    monkeypatch.setattr(numerics, "cpu_has_avx2_fma", lambda: True)
    env = {"MKL_CBWR": "COMPATIBLE"}
    added = numerics.pin_cpu_paths(env)
    assert env["MKL_CBWR"] == "COMPATIBLE" and "MKL_CBWR" not in added     # the user's choice kept
    assert {k: env[k] for k in numerics.CAPS if k != "MKL_CBWR"} == {k: v for k, v in numerics.CAPS.items()
                                                                      if k != "MKL_CBWR"}
    assert numerics.pin_cpu_paths({"LICAMPOSE_NATIVE_CPU": "1"}) == {}   # opted out
    monkeypatch.setattr(numerics, "cpu_has_avx2_fma", lambda: False)
    assert numerics.pin_cpu_paths({}) == {}   # telling ATen "avx2" on such a CPU would crash it


def test_cpu_flags_are_read_from_cpuinfo(monkeypatch, tmp_path):
    monkeypatch.setattr(numerics.platform, "machine", lambda: "x86_64")
    info = tmp_path / "cpuinfo"
    info.write_text("processor : 0\nflags\t\t: fpu sse4_2 avx avx2 fma bmi2\n")
    assert numerics.cpu_has_avx2_fma(str(info))
    info.write_text("processor : 0\nflags\t\t: fpu sse4_2 avx\n")
    assert not numerics.cpu_has_avx2_fma(str(info))
    assert not numerics.cpu_has_avx2_fma(str(tmp_path / "missing"))
    monkeypatch.setattr(numerics.platform, "machine", lambda: "aarch64")
    assert not numerics.cpu_has_avx2_fma(str(info))


def _fresh(code: str, **env) -> str:
    clean = {k: v for k, v in os.environ.items() if k not in numerics.CAPS and k != "LICAMPOSE_NATIVE_CPU"}
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**clean, "PYTHONPATH": str(ROOT), **env},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-1500:]
    return r.stdout.strip()


def test_importing_pipeline_caps_torch_in_a_fresh_process_and_children_inherit_it():
    if not numerics.cpu_has_avx2_fma():
        return   # nothing is capped on this CPU (documented)
    code = ("import pipeline, os, subprocess, sys, torch; print(torch.backends.cpu.get_cpu_capability()); "
            "print(subprocess.run([sys.executable, '-c', 'import os; print(os.environ[\"ATEN_CPU_CAPABILITY\"])'],"
            " capture_output=True, text=True).stdout.strip())")
    assert _fresh(code).split() == ["AVX2", "avx2"]
    assert _fresh("import pipeline, os; print(os.environ.get('ATEN_CPU_CAPABILITY', 'unset'))",
                  LICAMPOSE_NATIVE_CPU="1") == "unset"


def test_the_fingerprint_tells_apart_a_machine_whose_kernels_differ():
    """The digests change when one library runs other kernels (ATen's generic ones here, as an
    AVX-512 machine without the caps would run its own); run twice they are the same."""
    cmd = "import sys; from sim.fingerprint import main; sys.exit(0 if main([]) in (0, 1) else 2)"
    a = json.loads(_fresh(cmd, PYOPENGL_PLATFORM="egl"))
    b = json.loads(_fresh(cmd, PYOPENGL_PLATFORM="egl"))
    assert a["digests"] == b["digests"] and a["matches"] == (not a["differs"])
    generic = json.loads(_fresh(cmd, PYOPENGL_PLATFORM="egl", ATEN_CPU_CAPABILITY="default"))
    assert generic["torch_cpu_capability"] == "DEFAULT"
    assert generic["digests"]["simulation"] != a["digests"]["simulation"]
    assert generic["digests"]["training_step"] != a["digests"]["training_step"]


def test_the_network_fingerprint_is_stable_and_tells_apart_other_kernels():
    """pipeline.fingerprint's training steps of the study's networks: the same digests in two fresh
    processes, others when oneDNN runs other kernels (as a machine with another ISA would)."""
    if not numerics.cpu_has_avx2_fma():
        return   # no caps here: the default kernels may be SSE4.1's already
    cmd = "import json; from pipeline.fingerprint import network_digests; print(json.dumps(network_digests()))"
    a = json.loads(_fresh(cmd))
    b = json.loads(_fresh(cmd))
    assert a == b and set(a) == {"pose_step", "detect_step"}
    other = json.loads(_fresh(cmd, ONEDNN_MAX_CPU_ISA="SSE41"))
    assert other["pose_step"] != a["pose_step"] and other["detect_step"] != a["detect_step"]


def test_importing_sim_keeps_freed_memory_so_large_blocks_do_not_fault_in_again():
    """A freed 64 MiB block is reused without page faults once sim is imported (no mmap/munmap
    per block: the evaluation stages' kernel time, sim.numerics.keep_freed_memory);
    LICAMPOSE_GLIBC_MALLOC=1 leaves glibc's default, under which every such block faults in anew."""
    if sys.platform != "linux":
        return   # the setting is glibc's (documented)
    code = ("import resource, numpy as np, sim; n = 1 << 23; faults = []\n"
            "for _ in range(3):\n"
            "    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt; a = np.ones(n); del a\n"
            "    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)\n"
            "print(*faults)")
    # counted in faults, not pages: numpy asks for transparent huge pages on blocks this large
    kept = [int(x) for x in _fresh(code).split()]
    default = [int(x) for x in _fresh(code, LICAMPOSE_GLIBC_MALLOC="1").split()]
    assert kept[0] > 10 and max(kept[1:]) < kept[0] / 10, kept
    assert default[0] > 10 and min(default[1:]) > default[0] / 2, default
