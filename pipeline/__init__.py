"""The LiCamPose pipeline. Importing it first caps the CPU code paths (sim.numerics) before numpy
or PyTorch load, as importing sim does."""
from sim.numerics import keep_freed_memory, pin_cpu_paths

pin_cpu_paths()
keep_freed_memory()
