# ZEGGS (Ghorbani et al., 2023; one speaker, styles; BVH 60 fps): head in the torso's frame,
# takes split at transcript pauses (the release has no transcripts: a NAME.TextGrid or
# NAME.tsv of words beside each wav, from a forced aligner, is needed). One speaker, so the
# folds are by take (data.folds=take: NOT speaker-disjoint; Table 1 says so).
#   python experiments/reproduce.py data=zeggs data.root=/data/zeggs
_target_: hmjax.protocol.config.DataConfig
source: zeggs
root: ???
parallel_root: null
voices: []
sessions: []
max_utterances: null
folds: auto  # take
reader: {}   # options of hmjax.data.corpus.load_zeggs
label: null
