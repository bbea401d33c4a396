# @package _global_
# Table 3 (and the top-k comparison figure): each planner's pick among 1, 4 and all of 64 proposals (PDMS,
# EP, TTC) and the mean +- std over all its proposals (Hydra-MDP: its 64 best-scored vocabulary entries;
# DiffusionDrive: its 20 modes; iPad: its 64 refined proposals; Transfuser: its one trajectory). The
# trainings are Table 1's (reused).
# python train.py -m grid=proposal_quality
tracking:
  grid: proposal_quality
sampling:
  num_proposals: 64
evaluation:
  proposal_counts: [1, 4]
hydra:
  sweeper:
    params:
      model: default,transfuser,hydra_mdp,diffusiondrive,ipad
      seed: 0,1,2
