"""The `hmjax` command line: subcommands for people (corpus, demo).

Each subcommand lives in the module that owns its work; that module exposes
``add_arguments(parser)`` and ``run(args) -> int``. This file only wires them up and
imports a module when its subcommand is used, so ``hmjax --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# (command path, module, one-line help). Modules are imported lazily.
COMMANDS: list[tuple[tuple[str, ...], str, str]] = [
    (("corpus", "info"), "hmjax.corpus.cli", "load a corpus and print what was kept and excluded"),
    (
        ("corpus", "parallel"),
        "hmjax.parallel.builder",
        "build the time-aligned TTS parallel corpus",
    ),
    (("corpus", "demo"), "hmjax.corpus.demo", "write the SIMULATED IEMOCAP-shaped demo corpus"),
    (("speak",), "hmjax.speaking", "speak text with a TTS voice: wav, head motion (npz, BVH), mp4"),
    (("study", "build"), "hmjax.study.build", "make the perceptual study's videos and page"),
    (("study", "serve"), "hmjax.study.serve", "serve the rating page on 127.0.0.1"),
    (("study", "analyze"), "hmjax.study.analyze", "analyse the ratings (CI, Kruskal-Wallis, Dunn)"),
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
    demo = groups[()].add_parser("demo", help="run the main job on the built-in simulated corpus")
    demo.add_argument("--out", default="outputs/demo", help="results folder (outputs/demo)")
    demo.add_argument("--data-dir", default="outputs/data", help="corpora folder (outputs/data)")
    demo.add_argument("--minutes", type=float, default=30.0, help="simulated audio minutes (30)")
    demo.add_argument("--seed", type=int, default=0, help="random seed (0)")
    demo.add_argument("--no-grid", action="store_true", help="skip the states x iterations grid")
    demo.add_argument("--quiet", action="store_true", help="no progress bars")
    demo.set_defaults(_path=("demo",))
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


def _demo(args, devices: int | None) -> int:
    """Table 1 and Figure 2 of the paper on the built-in SIMULATED corpus."""
    if devices:
        from hmjax.devices import set_host_device_count

        set_host_device_count(devices)
    from hmjax.protocol import run_demo

    status = run_demo(
        args.out,
        minutes=args.minutes,
        seed=args.seed,
        data_dir=args.data_dir,
        grid=not args.no_grid,
        progress=not args.quiet,
    )
    return int(status or 0)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    devices, argv = _split_global(argv)
    parser, modules = _build_parser()
    path = next(
        (p for p in sorted(modules, key=len, reverse=True) if tuple(argv[: len(p)]) == p), None
    )
    if path is None:
        args = parser.parse_args(argv)  # prints help or a usage error for unknown commands
        if getattr(args, "_path", None) == ("demo",):
            return _demo(args, devices)
        parser.print_help()
        return 2
    if devices:
        from hmjax.devices import set_host_device_count

        set_host_device_count(devices)
    module = importlib.import_module(modules[path])
    sub = argparse.ArgumentParser(prog="hmjax " + " ".join(path))
    module.add_arguments(sub)
    return int(module.run(sub.parse_args(argv[len(path) :])) or 0)


if __name__ == "__main__":
    sys.exit(main())
