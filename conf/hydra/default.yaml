# Hydra's own settings, shared by the apps (reproduce, sweep, collect): each run's log and
# resolved config under the output folder, the working directory left alone (relative paths
# resolve against the folder the app is started from).
run:
  dir: ${paths.output_dir}/hydra/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.output_dir}/hydra/multirun-${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
