"""Hydra app: see :func:`hmjax.protocol.apps.collect_main` (configs in ../conf)."""

from hmjax.protocol.apps import collect_main

if __name__ == "__main__":
    collect_main()
