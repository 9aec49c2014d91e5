"""Hydra app: see :func:`hmjax.protocol.apps.sweep_main` (configs in ../conf)."""

from hmjax.protocol.apps import sweep_main

if __name__ == "__main__":
    sweep_main()
