# Table 1 (Sadoughi & Busso 2016, Sec. 5): five conditions x 5-fold speaker-disjoint CV.
#   python experiments/reproduce.py experiment=quick paths.output_dir=DIR
defaults:
  - data: demo
  - features: paper
  - model: jdbn
  - train: paper
  - adapt: paper
  - eval: paper
  - launcher: basic
  - paths: default
  - _self_
  - experiment: null

task: reproduce
# Also run the validation grid (Figure 2) before the CV; always on with model.select=grid.
grid: false
# Skip the units (CV folds, grid state counts) whose part is already written for this
# config hash, so a killed run resumes; resume=false recomputes every unit.
resume: true

hydra:
  run:
    dir: ${paths.output_dir}/hydra/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.output_dir}/hydra/multirun-${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
