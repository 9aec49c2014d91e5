# The baselines scored beside the conditions (eval.baselines): still, wobbler, shuffled,
# original. The wobbler is the procedural generator of robot and avatar projects:
# per-axis sinusoids (pitch, yaw, roll) gated by speech activity, i.e. the speaker-
# normalised intensity the features compute (hmjax.eval.baselines.WobblerParams).
_target_: hmjax.protocol.config.BaselinesConfig
wobbler:
  amplitude: [4.5, 7.5, 2.0]       # degrees
  frequency_hz: [2.2, 0.6, 1.3]
  gate_threshold: 0.0              # normalised intensity above which a frame is speech
  attack_s: 0.15                   # gate rise time constant
  release_s: 0.4                   # gate fall time constant
  frequency_jitter: 0.1            # relative per-utterance jitter of each frequency
