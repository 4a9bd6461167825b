shard_frames: 10
workers: 1
progress: true
