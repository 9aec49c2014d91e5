# Sec. 5: 5-fold speaker/session-disjoint CV; 80/20 speaker-disjoint validation grid.
_target_: hmjax.protocol.config.EvalConfig
num_folds: 5
fold: null               # an integer: only that fold (a multirun axis)
validation_fraction: 0.2
conditions: [M1, C1, C2, C3-1, C3-2]
knn_k: 5
knn_max_points: 10000
seed: 0
trajectories: 2
grid_conditions: [M1, C2, C3-1, C3-2]   # scored at every grid cell (C1 = M1's model)
