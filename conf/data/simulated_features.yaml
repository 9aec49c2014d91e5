# Features sampled from a random jDBN plus a per-voice "TTS" distortion (no audio): tests,
# the protocol benchmark. 4,000 utterances with a median of 3.5 s ~ IEMOCAP's 270 minutes.
_target_: hmjax.protocol.config.DataConfig
source: simulated_features
num_utterances: 400
median_s: 3.5
seed: 0
label: null
