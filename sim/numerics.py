"""One set of CPU code paths on every x86-64 machine, so that a config and seed give the same
bytes (data, weights, metrics) whichever CPU runs them.

numpy, PyTorch (ATen), MKL and oneDNN each pick their kernels by the CPU's instruction set at run
time, and kernels of different widths round differently. Measured (session 11): a fresh clone on
another machine (AMD EPYC, AVX2) simulated data that differed in its last bits from the earlier
sessions' machine's, and after training the study's metrics differed by up to 2.9 mm. Forcing any
one library down a level changes the bytes it writes (numpy: the LiDAR points; ATen and MKL: the
body meshes, hence every table), so each is capped at AVX2 + FMA (x86-64-v3), the widest level common to current x86
servers and laptops. On an AVX2 machine the caps change nothing (tested, bit-identical); on an
AVX-512 machine they cost some speed.

Not capped: Embree's ray casting (inside Open3D, and embreex) has no such switch; its AVX2 and
AVX-512 kernels both use FMA and return the closest hit of the same triangle test, but that is not
verified here. `python -m sim.fingerprint` checks a machine against the reference digests.

The caps are environment variables, read by each library when it loads, so `pin_cpu_paths` runs
when `sim` or `pipeline` is imported (their package __init__), before either imports numpy, and
child processes (shard workers, DVC stages) inherit them. A script that imports numpy before sim
or pipeline keeps numpy's native kernels: import sim first, or export the variables (printed by
`python -m sim.fingerprint --env`). A variable already set is left alone; LICAMPOSE_NATIVE_CPU=1
turns the caps off (speed over reproducibility); a CPU without AVX2 + FMA gets no caps (it runs
its own narrower kernels, reproducible only on its kind).
"""
from __future__ import annotations

import os
import platform

CAPS = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",   # numpy: no AVX-512 dispatch targets
    "ATEN_CPU_CAPABILITY": "avx2",                                 # PyTorch's CPU kernels
    "MKL_CBWR": "AVX2",                                            # MKL's conditional numerical reproducibility
    "ONEDNN_MAX_CPU_ISA": "AVX2",                                  # oneDNN (PyTorch's convolutions)
    # numpy's BLAS (matmul of float64 arrays, lstsq): OpenBLAS picks its kernels by CPU model, and
    # on AVX-512 parts its SkylakeX / Zen 4 ones; Haswell's are what the AVX2 machines run (session
    # 16: the corename on a family-26 AMD EPYC, and Zen's kernels give the same fingerprint)
    "OPENBLAS_CORETYPE": "Haswell",
}


def cpu_has_avx2_fma(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether this x86-64 CPU runs AVX2 + FMA code (the caps are only safe there: ATen would
    otherwise be told to run instructions the CPU lacks)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        with open(cpuinfo) as f:
            for line in f:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return {"avx2", "fma"} <= flags
    except OSError:
        pass
    return False


def pin_cpu_paths(environ=None) -> dict:
    """Set the caps (CAPS) in `environ` (default os.environ) where unset; returns those set."""
    environ = os.environ if environ is None else environ
    if environ.get("LICAMPOSE_NATIVE_CPU", "") not in ("", "0") or not cpu_has_avx2_fma():
        return {}
    added = {k: v for k, v in CAPS.items() if k not in environ}
    environ.update(added)
    return added


# glibc's malloc serves every block above its mmap threshold (128 KiB, rising to at most 32 MiB)
# with a fresh mmap and returns it with munmap on free, so each new tensor of that size page-faults
# in anew. The volumetric networks' activations (batch 8 x 32 channels x 32^3 floats = 33.5 MiB)
# and heatmap volumes are such blocks, allocated and freed for every batch. Measured on the 2-core
# study VM (session 15): the target evaluation stage spent 47 of its 95 s in the kernel (17 million
# page faults); with freed memory kept in the heap, 1.4 s, 64.5 s wall, the same bytes written, for
# 18 % more peak memory (1.57 GB against 1.33). Like the CPU caps, this runs when sim or pipeline is
# imported; LICAMPOSE_GLIBC_MALLOC=1 leaves malloc as it is.
M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4     # mallopt parameter numbers (glibc malloc.h)


def keep_freed_memory(environ=None) -> bool:
    """Make glibc's malloc keep freed memory for reuse (no mmap per large block, no trimming);
    returns whether it did (False off glibc, or when LICAMPOSE_GLIBC_MALLOC is set)."""
    environ = os.environ if environ is None else environ
    if environ.get("LICAMPOSE_GLIBC_MALLOC", "") not in ("", "0") or platform.system() != "Linux":
        return False
    import ctypes
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):   # not glibc (e.g. musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    # 2^31 - 1 bytes: freed memory at the heap's top is never handed back to the kernel mid-run
    return bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, 2**31 - 1))
