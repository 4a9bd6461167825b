shard_frames: 10     # frames per Parquet shard (the unit of atomic writes, resume and parallelism)
workers: 1           # shards generated in parallel within one job (joblib processes)
progress: true
