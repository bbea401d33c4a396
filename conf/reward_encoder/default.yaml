# Reward encoder sizes as in the reference (RewardEncoderV7). The noise sigma is a top-level training key.
embed_dim: 256  # E per reward
cond_dim: 256  # condition vector r_c
continuous_hidden: 1024  # sinusoid(E) -> hidden -> E
array_hidden: 512  # flattened array -> hidden -> E
fusion_hidden: null  # concat(R * E) -> hidden -> cond_dim; null: R * E
null_init_std: 0.02  # null tokens ~ N(0, std^2)
# CFG dropout modes per sample (must sum to 1); in the partial mode each reward drops with drop_each_p.
keep_all: 0.5
drop_all: 0.1
drop_each: 0.4
drop_each_p: 0.5
