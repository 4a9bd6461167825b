"""The simulator. Importing it first caps the CPU code paths of numpy, PyTorch, MKL and oneDNN at
AVX2 so that data and metrics are the same bytes on every x86-64 machine (sim.numerics)."""
from sim.numerics import keep_freed_memory, pin_cpu_paths

pin_cpu_paths()
keep_freed_memory()
