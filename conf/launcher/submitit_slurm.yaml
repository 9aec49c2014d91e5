# @package _global_
# A SLURM cluster (pip install 'hmjax[cluster]', i.e. hydra-submitit-launcher 1.2.0).
# Paths must be on a shared file system: results parts, data and the compilation cache.
defaults:
  - override /hydra/launcher: submitit_slurm

launcher:
  _target_: hmjax.protocol.config.LauncherConfig
  name: submitit_slurm
  jax_platforms: cpu
  host_devices: 4         # keep equal to hydra.launcher.cpus_per_task
  jobs_per_host: 1
  compilation_cache: ${paths.cache_dir}/jax
  progress: false

hydra:
  launcher:
    timeout_min: 60
    cpus_per_task: 4
    mem_gb: 16
    tasks_per_node: 1
    nodes: 1
    array_parallelism: 64
