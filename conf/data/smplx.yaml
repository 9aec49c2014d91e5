# SMPL-X poses (BEAT2 layout: smplxflame_30/*.npz, wave16k/*.wav, textgrid/*.TextGrid):
# the head's rotation in the torso's frame from the axis-angle neck and head joints,
# takes split at transcript pauses, speaker-disjoint folds.
#   python experiments/reproduce.py data=smplx data.root=/data/beat_english_v2.0.0
_target_: hmjax.protocol.config.DataConfig
source: beat2
root: ???
parallel_root: null
voices: []
sessions: []  # speakers to keep, empty: all
max_utterances: null
folds: auto  # speaker
reader: {}   # options of hmjax.data.corpus.load_beat2
label: null
