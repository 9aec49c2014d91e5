# Merge the parquet parts of an output directory and render table1.md and figures.
#   python experiments/collect.py paths.output_dir=DIR [experiment=...]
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

task: collect
# Also run the validation grid (Figure 2) before the CV; always on with model.select=grid.
grid: false

hydra:
  run:
    dir: ${paths.output_dir}/hydra/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.output_dir}/hydra/multirun-${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
