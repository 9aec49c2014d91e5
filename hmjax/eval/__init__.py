"""Evaluation in numpy: CCA, KLD, motion statistics, baselines."""
