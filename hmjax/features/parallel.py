"""Re-exports of :mod:`hmjax.features.workers` (renamed: :mod:`hmjax.parallel` is the
parallel corpus)."""

from hmjax.features.workers import available_cores, parallel_map

__all__ = ["available_cores", "parallel_map"]
