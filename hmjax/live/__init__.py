"""Text and audio in, head motion out: the streaming model and ``hmjax speak``.

Its modules are imported on first use (``hmjax.live.MODULE`` after ``import hmjax``).
"""

from hmjax._util.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {}, globals(), submodules=True)
