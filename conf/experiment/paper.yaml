# @package _global_
# The paper's settings (Sec. 5): K=18 / 4 EM iterations (M1, C1, C3); K=16 / 4 (C2);
# C3-1 4 and C3-2 2 MAP iterations with n_p/(n_p+n)=0.5; 5 folds; grid 8-26 x 1-6.
defaults:
  - override /conditions: paper
  - override /model: jdbn
  - override /train: paper
  - override /adapt: paper
  - override /eval: paper

grid: true
