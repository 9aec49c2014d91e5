"""BVH head motion: re-exports of :mod:`hmjax.formats.bvh`, where the format now lives.

The format sits below both its reader (:mod:`hmjax.features.headmotion`) and its writers
(this package, :mod:`hmjax.agent`), so neither imports the other.
"""

from hmjax.formats.bvh import (
    BVH_CHANNEL_ORDERS,
    angles_to_euler,
    check_angles,
    euler_to_angles,
    read_bvh,
    write_bvh,
)

__all__ = [
    "BVH_CHANNEL_ORDERS",
    "angles_to_euler",
    "check_angles",
    "euler_to_angles",
    "read_bvh",
    "write_bvh",
]
