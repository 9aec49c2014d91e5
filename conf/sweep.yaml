# Figure 2 (Sec. 5.1): one state count of the states x iterations grid per job.
#   python experiments/sweep.py -m conditions.num_states=range(8,28,2) eval.fold=0,1,2,3,4
defaults:
  - protocol
  - _self_
  - experiment: null

task: sweep
# eval.fold=null: the 80/20 speaker-disjoint validation split; an integer: CV fold f.
grid: true
# Skip the units (CV folds, grid state counts) whose part is already written for this
# config hash, so a killed run resumes; resume=false recomputes every unit.
resume: true
