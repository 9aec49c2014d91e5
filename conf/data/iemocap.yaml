# The IEMOCAP release (Busso et al., 2008) as the paper uses it (Sec. 3): the marker wearer
# of each dialog, 10 speakers in 5 sessions, leave-one-session-out CV (5 folds), per-speaker
# normalisation. Build its parallel corpus first (ROOT-parallel): hmjax corpus parallel ROOT
#   python experiments/reproduce.py data=iemocap data.root=/data/IEMOCAP_full_release
# Quick runs: data.sessions=[1,2] data.max_utterances=200.
_target_: hmjax.protocol.config.DataConfig
source: iemocap
root: ???
parallel_root: null
voices: []
sessions: []
max_utterances: null
folds: auto  # session: one fold per session
# Reader options (hmjax.data.corpus.load_iemocap), e.g. +data.reader.exclude=/path/overlapped.txt
reader: {}
label: null
