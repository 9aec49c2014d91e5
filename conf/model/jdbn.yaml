# jDBN-3 (Sec. 3): full-covariance speech (6-d) and head (3-d) Gaussians per state. Each
# condition's K is in the conditions group (conf/conditions/paper.yaml).
_target_: hmjax.protocol.config.ModelConfig
select: paper            # paper (the conditions group) | grid (best cell of the validation grid)
grid_states: [8, 10, 12, 14, 16, 18, 20, 22, 24, 26]
covariance_reg: 1.0e-3
synthesis: mmse          # mmse | viterbi | sample
smooth_hz: null
