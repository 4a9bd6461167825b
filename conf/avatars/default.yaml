# anny bodies: mostly adults of varied height and build, a few children (basketball default).
# Every key at its default (conf/defaults/avatars.yaml, generated from sim.avatars.AvatarConfig).
