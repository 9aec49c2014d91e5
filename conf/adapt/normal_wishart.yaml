# MAP with the Normal-Wishart posterior mode and a relevance factor (GMM-UBM style).
defaults:
  - paper
  - _self_
relevance: 16.0
covariance_form: normal_wishart
