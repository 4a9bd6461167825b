# Dataset output (shard size, parallel shard processes, progress): every key at its default
# (conf/defaults/output.yaml, generated from sim.config.OutputConfig).
