# Lightning Trainer arguments (any Trainer keyword may be added here or with +trainer.key=value).
accelerator: cpu
devices: 1
precision: 32-true
log_every_n_steps: 10
gradient_clip_val: null
num_sanity_val_steps: 0
