# @package _global_
# A Ray cluster (pip install 'hmjax[cluster]': hydra-ray-launcher 1.2.2, ray 2.61).
# hydra-ray-launcher 1.2.2 needs cloudpickle < 3, so joblib <= 1.5: it cannot join the dev
# environment (constraints.txt: joblib 1.6.0, cloudpickle 3.1.3); use its own environment.
# Uses a running cluster (`ray start --head` / RAY_ADDRESS).
defaults:
  - override /hydra/launcher: ray

launcher:
  _target_: hmjax.protocol.config.LauncherConfig
  name: ray
  jax_platforms: cpu
  host_devices: 2
  jobs_per_host: 1
  compilation_cache: ${paths.cache_dir}/jax
  progress: false

hydra:
  launcher:
    ray:
      init:
        address: auto
      remote:
        num_cpus: 2
