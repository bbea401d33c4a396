# SLURM jobs of a multirun (Hydra's submitit launcher): one job per run of the grid.
#   python train.py -m grid=table4 hydra/launcher=slurm hydra.launcher.partition=YOURS \
#       tracking.root=/shared/runs data.root=/shared/data
# tracking.root and data.root must be on storage every node sees (the run store and the labeled data).
defaults:
  - submitit_slurm
timeout_min: 240
cpus_per_task: 8
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 64
nodes: 1
array_parallelism: 32
