# EM iterations (Sec. 5.1): 4 for the natural model and for C2; the grid runs 1..6 from
# one training run per state count (per-iteration snapshots).
_target_: hmjax.protocol.config.TrainConfig
num_iters: 4
c2_num_iters: 4
grid_iters: 6
seed: 0
init_max_frames: 300000   # LBG on a subset of whole utterances; EM on all frames
