"""The `hmjax` command line: subcommands for people (corpus, demo).

One entry point. Each subcommand is a module of :mod:`hmjax.cli` that exposes
``add_arguments(parser)`` and ``run(args) -> int`` and calls the library; this file only
wires them up and imports a module when its subcommand is used, so ``hmjax --help`` stays
fast. ``--host-devices N`` (before the command) is applied before that import, so before
JAX starts.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# (command path, module[:object], one-line help). The module (or its ``object``, for a
# module with several subcommands) has ``add_arguments`` and ``run``; imported lazily.
COMMANDS: list[tuple[tuple[str, ...], str, str]] = [
    (("demo",), "hmjax.cli.demo", "run the main job on the built-in simulated corpus"),
    (("report",), "hmjax.cli.report", "the one-page results report of a protocol run"),
    (("corpus", "info"), "hmjax.cli.corpus", "load a corpus and print what was kept and excluded"),
    (
        ("corpus", "parallel"),
        "hmjax.cli.parallel",
        "build the time-aligned TTS parallel corpus",
    ),
    (("corpus", "from-video"), "hmjax.cli.video", "a folder corpus from talking-head videos"),
    (("corpus", "demo"), "hmjax.cli.simulated", "write the SIMULATED IEMOCAP-shaped demo corpus"),
    (("corpus", "train"), "hmjax.cli.train", "train the models of hmjax speak on a corpus"),
    (
        ("speak",),
        "hmjax.cli.speak",
        "speak text with a TTS voice: wav, head motion (npz, BVH), mp4",
    ),
    (
        ("serve",),
        "hmjax.cli.serve",
        "serve head motion (HTTP, WebSockets) and a page with a live 3-D head",
    ),
    (("study", "build"), "hmjax.cli.study:build", "make the perceptual study's videos and page"),
    (("study", "serve"), "hmjax.cli.study:serve", "serve the rating page on 127.0.0.1"),
    (
        ("study", "analyze"),
        "hmjax.cli.study:analyze",
        "analyse the ratings (CI, Kruskal-Wallis, Dunn)",
    ),
]


def _build_parser() -> tuple[argparse.ArgumentParser, dict[tuple[str, ...], str]]:
    parser = argparse.ArgumentParser(prog="hmjax", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--host-devices",
        type=int,
        default=None,
        help="split work over N CPU devices (sets XLA_FLAGS before JAX starts)",
    )
    groups: dict[tuple[str, ...], argparse._SubParsersAction] = {
        (): parser.add_subparsers(dest="command", metavar="COMMAND")
    }
    modules: dict[tuple[str, ...], str] = {}
    for path, module, help_text in COMMANDS:
        for depth in range(1, len(path)):
            prefix = path[:depth]
            if prefix not in groups:
                sub = groups[prefix[:-1]].add_parser(prefix[-1], help=f"{prefix[-1]} commands")
                groups[prefix] = sub.add_subparsers(dest=f"command_{depth}", metavar="COMMAND")
        sub = groups[path[:-1]].add_parser(path[-1], help=help_text)
        sub.set_defaults(_path=path)
        modules[path] = module
    return parser, modules


def _split_global(argv: list[str]) -> tuple[int | None, list[str]]:
    """Take ``--host-devices N`` (before the command) off the argument list."""
    devices = None
    while argv and argv[0].startswith("--host-devices"):
        flag = argv.pop(0)
        value = flag.partition("=")[2] or (argv.pop(0) if argv else "")
        if not value.isdigit():
            raise SystemExit(f"hmjax: --host-devices needs a positive integer, got {value!r}")
        devices = int(value)
    return devices, argv


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    devices, argv = _split_global(argv)
    parser, modules = _build_parser()
    path = next(
        (p for p in sorted(modules, key=len, reverse=True) if tuple(argv[: len(p)]) == p), None
    )
    if path is None:
        parser.parse_args(argv)  # prints help or a usage error for unknown commands
        parser.print_help()
        return 2
    if devices:
        from hmjax._util.devices import set_host_device_count

        set_host_device_count(devices)
    name, _, attribute = modules[path].partition(":")
    command = importlib.import_module(name)
    if attribute:
        command = getattr(command, attribute)
    sub = argparse.ArgumentParser(prog="hmjax " + " ".join(path))
    command.add_arguments(sub)
    return int(command.run(sub.parse_args(argv[len(path) :])) or 0)


if __name__ == "__main__":
    sys.exit(main())
