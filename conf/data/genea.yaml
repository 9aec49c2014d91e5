# GENEA 2023 (Talking With Hands; the main agent's BVH 30 fps, wav, tsv words): head
# rotation in the torso's frame (the head joint relative to the upper spine), long takes
# split into 1-15 s utterances at transcript pauses, speaker-disjoint folds.
# Parallel corpus first: hmjax corpus parallel ROOT
#   python experiments/reproduce.py data=genea data.root=/data/genea2023_dataset
_target_: hmjax.protocol.config.DataConfig
source: genea
root: ???
parallel_root: null
voices: []
sessions: []  # speakers to keep (session = speaker id), empty: all
max_utterances: null
folds: auto  # speaker
reader: {}   # options of hmjax.data.corpus.load_genea
label: null
