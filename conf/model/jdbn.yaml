# jDBN-3 (Sec. 3): K states, full-covariance speech (6-d) and head (3-d) Gaussians.
_target_: hmjax.protocol.config.ModelConfig
num_states: 18           # M1 / C1 / C3 (paper)
c2_num_states: 16        # C2 (paper)
select: paper            # paper | grid (best cell of the validation grid)
grid_states: [8, 10, 12, 14, 16, 18, 20, 22, 24, 26]
covariance_reg: 1.0e-3
synthesis: mmse          # mmse | viterbi | sample
smooth_hz: null
