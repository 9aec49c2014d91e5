# BEAT (Liu et al., 2022), BVH release: head rotation in the torso's frame (the head joint
# relative to the upper spine), long takes split into 1-15 s utterances at transcript
# pauses, speaker-disjoint folds. Parallel corpus first: hmjax corpus parallel ROOT
#   python experiments/reproduce.py data=beat data.root=/data/beat_english_v0.2.1
_target_: hmjax.protocol.config.DataConfig
source: beat
root: ???
parallel_root: null
voices: []
sessions: []  # speakers to keep (BEAT: session = speaker id), empty: all
max_utterances: null
folds: auto  # speaker
reader: {}   # options of hmjax.data.corpus.load_beat
label: null
