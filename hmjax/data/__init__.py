"""Host-side data: file formats (the model file included), features, corpora,
videos, TTS voices, the parallel corpus, the simulated corpus.

Its modules are imported on first use (``hmjax.data.MODULE`` after ``import hmjax``).
"""

from hmjax._util.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {}, globals(), submodules=True)
