# python train.py [reward=score_only|sub_rewards|per_timestep] [sigma=0.05] [model=paper] [trainer=gpu] ...
# The main job on the embedded default: label the data if missing, train stage 1 and stage 2, evaluate on
# the test split, print the results table and write the run's record into its Hydra output folder.
defaults:
  - world: default
  - sim: navsim
  - features: default
  - vocab: default
  - data: default
  - pair_draws: default
  - reward: per_timestep
  - model: default
  - sampling: default  # inference: proposals and selection at evaluation (not part of the trained model)
  - sampling@stage2_sampling: default  # training: the proposals stage 2 trains the selector on
  - evaluation: default  # inference: the split evaluated (the test split's size) and what is measured
  - trainer: cpu
  - logger: csv
  - _self_
  # After _self_, so that their values replace this file's defaults (the command line still wins):
  - cell: null  # one named cell of an ablation table (conf/cell/), chosen by the grids
  - grid: null  # a named Hydra multirun (conf/grid/): python train.py -m grid=table4
seed: 0
sigma: 0.05  # std of the Gaussian noise on the continuous rewards (EP, PDM score), training only
batch_size: 16
num_workers: 0  # DataLoader workers (0: in the training process)
threads: null  # torch intra-op threads of the run (null: torch's default); 1 with a parallel launcher's jobs
label_workers: null  # processes labeling missing data and scoring stage 2 / evaluation; null: every core
resume: null  # a checkpoint path to continue from (e.g. <run>/checkpoints/last.ckpt)
stages:  # one fit: stage-1 epochs, then stage-2 epochs (the Trainer runs their sum)
  stage1_epochs: 8
  stage2_epochs: 1  # 0: no stage 2
  stage2_vocab_draws: 32  # vocabulary trajectories (inverse density) beside the N proposals per scene
  stage2_lr: 0.0003
  stage2_scene_fraction: 0.4  # share of the scenes each stage-2 epoch labels online (scored online, ~20 ms a scene)
losses:
  decoder: 40.0
  selector: 10.0
  perception:
    agent_class: 10.0
    agent_box: 1.0
    bev: 14.0
    imitation: 10.0
    match_class: 10.0
    match_xy: 1.0
  selector_ttc_bound: 2.0  # s, the paper's t_bound of the continuous stage-2 TTC label
optim:
  lr: 0.001
  weight_decay: 0.0001
  warmup_fraction: 0.03
  min_lr: 0.000001
tracking:
  root: outputs/runs  # the run store: one folder per run (on a cluster: storage every node sees)
  skip_done: true  # a run whose whole config (training + inference) matches a finished run is skipped
  resume_unfinished: true  # a model whose training was cut off resumes from that run's last checkpoint
  reuse_training: true  # a run that changes only inference knobs re-evaluates the trained checkpoint
  grid: null  # set by conf/grid/<name>.yaml: the grid this run belongs to
  cell: null  # set by conf/cell/<name>.yaml: the ablation cell this run belongs to
hydra:
  run:
    dir: ${tracking.root}/${run_id:}  # <UTC time to the microsecond>-<random>: distinct for runs started together
  sweep:
    dir: ${tracking.root}/multirun/${now:%Y-%m-%d_%H-%M-%S}  # Hydra's multirun.yaml of each sweep
    subdir: ${run_id:}  # the run store finds runs at any depth under tracking.root
