# @package _global_
# Real submitit jobs as processes on this machine (hydra-submitit-launcher's local
# executor, in the dev extra): the cluster path of launcher=submitit_slurm without a
# cluster. Every job of a sweep starts at once, so each gets one host device.
defaults:
  - override /hydra/launcher: submitit_local

launcher:
  _target_: hmjax.protocol.config.LauncherConfig
  name: submitit_local
  jax_platforms: cpu
  host_devices: 1
  jobs_per_host: 1
  compilation_cache: ${paths.cache_dir}/jax
  progress: false

hydra:
  launcher:
    timeout_min: 60       # submitit kills a job that runs longer
