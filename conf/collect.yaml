# Merge the parquet parts of an output directory and render table1.md and figures.
#   python experiments/collect.py paths.output_dir=DIR [experiment=...]
defaults:
  - protocol
  - _self_
  - experiment: null

task: collect
# Also run the validation grid (Figure 2) before the CV; always on with model.select=grid.
grid: false
