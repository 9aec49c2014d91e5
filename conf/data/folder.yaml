# A folder corpus (NAME.wav + NAME.headpose.csv/.bvh, speakers.csv) and its parallel
# corpus (`hmjax corpus parallel ROOT` writes ROOT-parallel/): data.root=... required.
_target_: hmjax.protocol.config.DataConfig
source: folder
root: ???
parallel_root: null
voices: []
label: null
