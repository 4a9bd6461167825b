# The embedded procedural motion library (no download): see docs/motion.md. Its action weights,
# speeds and blending: the generated defaults (conf/defaults/motion.yaml: sim.motion.clip.MotionConfig).
source: library
