"""``hmjax serve``: the head-motion service and its page (:mod:`hmjax.serve`).

Models are loaded (default models trained on first use), compiled and calibrated before
the port opens; then ``GET /healthz`` answers ok. SIGINT or SIGTERM stops it (exit 0).
"""

from __future__ import annotations

import argparse
import os
import sys

from hmjax.data.tts.voices import EXAMPLES

__all__ = ["add_arguments", "run"]

# (flag, Limits field, type, help)
_LIMITS = [
    ("--max-streams", "max_streams", int, "WebSocket streams open at once"),
    ("--max-text", "max_text_chars", int, "longest text to speak, in characters"),
    ("--max-message-bytes", "max_message_bytes", int, "largest WebSocket message in bytes"),
    ("--idle", "idle_s", float, "seconds a stream may wait for the client"),
    ("--header-timeout", "header_s", float, "seconds a client has to send a request's headers"),
    ("--body-timeout", "body_s", float, "seconds a client has to send a request's body"),
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax serve``."""
    from hmjax.serve.config import Limits

    parser.description = (
        "Serve head motion over HTTP and WebSockets (POST /v1/speak, WS /v1/stream, "
        "WS /v1/speak-stream, GET /healthz, /openapi.json) and a page with a live 3-D head at "
        "/. Binds 127.0.0.1 unless --host; any other host needs --token."
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    parser.add_argument("--port", type=int, default=8765, help="port (8765; 0: any free port)")
    parser.add_argument(
        "--voice",
        action="append",
        default=None,
        help="a voice to serve with its default model (C3-1, trained once and cached): female "
        "(the default), male, or BACKEND:VOICE (" + ", ".join(EXAMPLES) + "); repeat for more; "
        "the first is the default voice",
    )
    parser.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="PATH",
        help="a speak model file (hmjax corpus train); serves its voice; repeatable",
    )
    parser.add_argument(
        "--token",
        default=os.environ.get("HMJAX_TOKEN"),
        help="shared secret every request must carry (Authorization: Bearer TOKEN, ?token=, "
        "or the page's cookie); default $HMJAX_TOKEN; required off loopback",
    )
    parser.add_argument(
        "--cors",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="allow browser pages from ORIGIN (e.g. https://example.org); repeatable",
    )
    parser.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a host name the server answers to besides the address it is bound to, "
        "localhost, 127.0.0.1 and [::1] (other Host headers get 421: DNS rebinding); "
        "repeatable",
    )
    defaults = Limits()
    for flag, name, kind, what in _LIMITS:
        value = getattr(defaults, name)
        parser.add_argument(flag, dest=name, type=kind, default=value, help=f"{what} ({value})")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="compute processes, each with its own copy of the models (default: the CPU "
        "count, at most 8)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Run ``hmjax serve``; 2 on a bad option."""
    from hmjax.serve import Limits, ServeConfig, ServeError, serve

    voices = args.voice if args.voice is not None else ([] if args.model else ["female"])
    try:
        limits = Limits(**{name: getattr(args, name) for _, name, _, _ in _LIMITS})
        config = ServeConfig(
            host=args.host,
            port=args.port,
            voices=tuple(voices),
            models=tuple(args.model),
            token=args.token or None,
            cors=tuple(args.cors),
            allow_hosts=tuple(args.allow_host),
            limits=limits,
            **({"workers": args.workers} if args.workers is not None else {}),
        )
        return serve(config, progress=not args.quiet)
    except ServeError as err:
        print(f"hmjax serve: error: {err}", file=sys.stderr)
        return 2
