# Local parallel jobs of a multirun (Hydra's joblib launcher): python train.py -m grid=table4 hydra/launcher=local_parallel
# Give each job one torch thread and one scoring process, so that n_jobs jobs share the cores without
# oversubscription: add threads=1 label_workers=1 to the command line.
defaults:
  - joblib
n_jobs: 2
