# One job on a GPU (JAX_PLATFORMS=cuda); the compilation cache is shared as on CPU.
_target_: hmjax.protocol.config.LauncherConfig
name: gpu
jax_platforms: cuda
host_devices: 1
jobs_per_host: 1
compilation_cache: ${paths.cache_dir}/jax
progress: true
