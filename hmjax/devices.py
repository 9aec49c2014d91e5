"""Process-wide device setup that JAX reads once, at backend start.

XLA runs the per-step work of a scan on one thread; splitting the lanes of a packed batch
over several *host* devices runs them on several cores. The number of host devices is a
process-wide XLA flag, so the library never sets it behind the user's back: call
:func:`set_host_device_count` (or ``hmjax --host-devices N``) before JAX starts.
"""

from __future__ import annotations

import os
import re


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
    import jax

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
