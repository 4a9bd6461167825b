# AMASS clips (SMPL+H or SMPL-X npz), retargeted onto the anny avatars. AMASS is licence-gated:
# download it yourself and list the files, e.g. motion.amass_files='[/data/amass/CMU/01/01_01_poses.npz]'
# The other keys: the generated defaults (conf/defaults/motion.yaml: sim.motion.clip.MotionConfig).
source: amass
