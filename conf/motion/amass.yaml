# AMASS clips (SMPL+H or SMPL-X npz), retargeted onto the anny avatars. AMASS is licence-gated:
# download it yourself and list the files, e.g. motion.amass_files='[/data/amass/CMU/01/01_01_poses.npz]'
source: amass
amass_files: []
action_weights:
  walk: 3.0
  run: 2.0
  dribble: 2.0
  idle: 1.0
  turn: 0.5
  jump: 0.5
  shoot: 0.7
  defend: 1.0
  wave: 0.3
  reach: 0.3
  squat: 0.2
walk_speed: [0.9, 1.6]
run_speed: [2.5, 4.0]
dribble_speed: [1.0, 2.5]
action_duration: [3.0, 8.0]
blend_time: 0.5
amass_pelvis_height: 0.93
