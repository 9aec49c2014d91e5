# @package _global_
# A Ray cluster (pip install 'hmjax[cluster]': hydra-ray-launcher 1.2.2, ray 2.61; ray
# needs cloudpickle < 3). Uses a running cluster (`ray start --head` / RAY_ADDRESS).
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
