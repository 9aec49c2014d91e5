# K and iteration counts of each condition's jDBN, the paper's (Sec. 5.1). M1 and C1 are one
# model (natural speech + head); C3-1 and C3-2 MAP-adapt it on the parallel corpus, so they
# have its K and count MAP iterations; C2 is trained on the parallel corpus.
_target_: hmjax.protocol.config.ConditionsConfig
num_states: 18       # M1, C1, C3-1, C3-2; a sweep job's K (sweep.py -m conditions.num_states=...)
num_iters: 4         # EM iterations of that model
c2_num_states: 16    # C2
c2_num_iters: 4
c31_iters: 4         # C3-1: MAP, means only
c32_iters: 2         # C3-2: MAP, means and covariances
