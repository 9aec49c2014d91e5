# The SIMULATED demo corpus (hmjax.data.simulated), generated on first use, with its parallel
# corpus (espeak-ng voices en-us and en-us+f3). Results are labelled "simulated".
_target_: hmjax.protocol.config.DataConfig
source: demo
root: ${paths.data_dir}/demo-corpus
parallel_root: null
voices: []
minutes: 30.0
seed: 0
label: null
