"""Motion for the simulator: one representation (sim.motion.joints, MotionClip), two sources
(the embedded procedural library and AMASS files), one retargeting path onto anny avatars, and
resampling to the scene frame rate. See docs/motion.md."""
from sim.motion.joints import NUM_JOINTS, SJ, SMPL_JOINTS, SMPL_PARENTS
from sim.motion.clip import LIBRARY_ACTIONS, LOCOMOTION_ACTIONS, MotionClip, MotionConfig
from sim.motion.resample import resample, sample_clip
from sim.motion.amass import load_amass

__all__ = ["NUM_JOINTS", "SJ", "SMPL_JOINTS", "SMPL_PARENTS", "LIBRARY_ACTIONS",
           "LOCOMOTION_ACTIONS", "MotionClip", "MotionConfig", "resample", "sample_clip",
           "load_amass"]
