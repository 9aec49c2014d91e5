# @package _global_
# Parallel jobs on this machine (hydra-joblib-launcher, loky worker processes). Each job
# gets cores / n_jobs host devices; all share the JAX compilation cache.
defaults:
  - override /hydra/launcher: joblib

launcher:
  _target_: hmjax.protocol.config.LauncherConfig
  name: joblib
  jax_platforms: cpu
  host_devices: null
  jobs_per_host: 2        # keep equal to hydra.launcher.n_jobs
  compilation_cache: ${paths.cache_dir}/jax
  progress: false

hydra:
  launcher:
    n_jobs: 2
