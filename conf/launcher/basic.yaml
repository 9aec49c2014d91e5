# One job at a time in this process (Hydra's basic launcher).
_target_: hmjax.protocol.config.LauncherConfig
name: basic
jax_platforms: cpu       # cpu unless a GPU is requested (launcher=gpu)
host_devices: null       # null: all available cores as host devices
jobs_per_host: 1
compilation_cache: ${paths.cache_dir}/jax
progress: true
