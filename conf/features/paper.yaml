# Sec. 3.2 / 4.1: per-speaker mean, global std (training folds only); per-voice
# normalisation of the synthetic speech, refitted on each fold's training part.
_target_: hmjax.protocol.config.FeaturesConfig
cache_dir: null          # default: <parallel corpus>/features-cache
num_workers: null        # extraction processes (spawned); null = all cores
normalisation: speaker
synthetic_normalisation: voice
