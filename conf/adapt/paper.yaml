# MAP adaptation (Sec. 4.3, eqs. 1-2): n_p/(n_p+n) = 0.5 for every state.
_target_: hmjax.protocol.config.AdaptConfig
prior_weight: 0.5
relevance: null          # a number tau: relevance-factor form n_p = tau instead
covariance_form: paper   # paper (eq. 2) | normal_wishart (adds the within-state scatter)
c31_iters: 4             # C3-1: means only
c32_iters: 2             # C3-2: means and covariances
grid_iters: 6
