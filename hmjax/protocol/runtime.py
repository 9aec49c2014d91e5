"""Per-job process setup (platform, host devices, compilation cache) and the code version."""

from __future__ import annotations

import os
import subprocess
from functools import cache
from pathlib import Path

from hmjax._util.version import __version__
from hmjax.protocol.config import LauncherConfig

__all__ = ["code_version", "setup_jax"]


def setup_jax(launcher: LauncherConfig) -> dict:
    """Configure JAX for one job; call before any JAX computation in the process.

    ``JAX_PLATFORMS`` becomes ``launcher.jax_platforms`` (``cpu`` unless a GPU is asked
    for) when the environment does not set it; the CPU is split into host devices (the
    available cores divided by ``jobs_per_host``, so parallel joblib jobs do not
    oversubscribe); the persistent compilation cache is shared by every job
    (``jax_persistent_cache_min_compile_time_secs=0``, so even quick compilations are
    reused). A worker process that already started JAX (joblib reuses workers) keeps its
    devices.

    Returns:
        What was set, for the log.
    """
    from hmjax._util.workers import available_cores

    os.environ.setdefault("JAX_PLATFORMS", launcher.jax_platforms)
    done = {"jax_platforms": os.environ["JAX_PLATFORMS"]}
    count = launcher.host_devices
    if count is None:
        count = max(1, available_cores() // max(1, launcher.jobs_per_host))
    import jax

    try:  # jax read the environment when imported; tell it too (ignored once started)
        jax.config.update("jax_platforms", os.environ["JAX_PLATFORMS"])
    except RuntimeError:
        pass

    if launcher.compilation_cache:
        path = Path(launcher.compilation_cache).expanduser().resolve()
        path.mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(path))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        done["compilation_cache"] = str(path)
    if "cpu" in os.environ["JAX_PLATFORMS"] and count > 1:
        from hmjax._util.devices import set_host_device_count

        try:
            set_host_device_count(count)
            done["host_devices"] = count
        except RuntimeError:  # a reused worker: JAX already runs with its devices
            done["host_devices"] = jax.local_device_count()
    return done


@cache
def code_version() -> str:
    """``hmjax <version>+g<commit>[.dirty]`` (git when available, else the version)."""
    version = f"hmjax {__version__}"
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout
        return f"{version}+g{sha.strip()}{'.dirty' if dirty.strip() else ''}"
    except (OSError, subprocess.SubprocessError):
        return version
