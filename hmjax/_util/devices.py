"""Devices: the process-wide host device count, and the mesh that splits lanes over devices.

XLA runs the per-step work of a scan on one thread; splitting the lanes of a packed batch
over several *host* devices runs them on several cores. The number of host devices is a
process-wide XLA flag, so the library never sets it behind the user's back: call
:func:`set_host_device_count` (or ``hmjax --host-devices N``) before JAX starts.

Which devices a batch is split over is decided once, by the caller, as a ``mesh``
(:func:`lanes_mesh`) passed to :func:`hmjax.pack` and the training loops
(:func:`hmjax.fit_batch`, :func:`hmjax.jdbn.adapt.adapt_batch`, their steps); ``mesh=None`` runs
on one device whatever the number of devices. No function reads the live device count.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

LANES = "lanes"  # the mesh axis the lanes of a batch are split along


def set_host_device_count(count: int) -> None:
    """Ask XLA for ``count`` CPU devices. Must run before JAX initialises its backend.

    Args:
        count: number of CPU devices (e.g. the number of cores).

    Raises:
        RuntimeError: if the JAX backend has already started with another device count.
    """
    if count < 1:
        raise ValueError(f"host device count must be >= 1, got {count}")
    flag = f"--xla_force_host_platform_device_count={count}"
    previous = os.environ.get("XLA_FLAGS")
    flags = re.sub(r"--xla_force_host_platform_device_count=\d+", "", previous or "")
    os.environ["XLA_FLAGS"] = (flags + " " + flag).strip()
    try:
        jax.config.update("jax_num_cpu_devices", count)
    except (AttributeError, RuntimeError):
        pass  # older JAX reads only XLA_FLAGS; a started backend is caught below
    if len(jax.devices("cpu")) != count:
        if previous is None:  # leave the environment as it was
            os.environ.pop("XLA_FLAGS")
        else:
            os.environ["XLA_FLAGS"] = previous
        raise RuntimeError(
            f"JAX already started with {len(jax.devices('cpu'))} CPU device(s); call "
            "hmjax.set_host_device_count before any JAX computation (or set XLA_FLAGS="
            f"{flag} in the environment)"
        )


def lanes_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh | None:
    """A one-axis mesh (axis ``"lanes"``) over ``devices``; ``None`` for a single device.

    Args:
        devices: the devices to split lanes over; default every local device
            (``jax.local_devices()``, in that order).
    """
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("lanes_mesh needs at least one device")
    if len(devices) == 1:
        return None
    return Mesh(np.array(devices), (LANES,))


def mesh_size(mesh: Mesh | None) -> int:
    """Devices in ``mesh`` (1 for ``None``)."""
    return 1 if mesh is None else mesh.size


def lanes_sharding(mesh: Mesh, *spec) -> NamedSharding:
    """``NamedSharding`` of ``mesh`` with partition spec ``spec`` (e.g. ``None, "lanes"``)."""
    return NamedSharding(mesh, PartitionSpec(*spec))
