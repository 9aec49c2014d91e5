"""Hydra app: see :func:`hmjax.protocol.apps.reproduce_main` (configs in ../conf)."""

from hmjax.protocol.apps import reproduce_main

if __name__ == "__main__":
    reproduce_main()
