# Slurm through the submitit launcher:  python -m sim -m seed=0,1,2,3 hydra/launcher=slurm
# Adjust partition/account for your cluster; each job writes its own dataset (out=...${seed}).
defaults:
  - submitit_slurm

timeout_min: 120
cpus_per_task: 4
mem_gb: 16
nodes: 1
tasks_per_node: 1
partition: null
array_parallelism: 64
