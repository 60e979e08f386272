"""The `gelloforce` command line: one verb per module, looked up in a registry.

Each command module exposes ``register(subparsers)``, which adds its sub-parser and
sets ``func`` to a handler taking the parsed namespace and returning an exit code.
Handlers import their heavy dependencies (MuJoCo, torch, SQLAlchemy) lazily, so
``gelloforce --help`` stays fast and one broken optional extra never breaks every verb.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

#: Modules that contribute sub-commands, in the order ``--help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "gelloforce.app.commands.virtual_gello",  # virtual-gello
    "gelloforce.app.commands.leader",  # doctor, calibrate
    "gelloforce.app.commands.control",  # control
    "gelloforce.app.commands.record",  # record, replay, dataset
    "gelloforce.app.commands.learn",  # train
    "gelloforce.app.commands.experiment",  # eval, experiment, experiment-record
    "gelloforce.app.commands.figure",  # figure
    "gelloforce.app.commands.study",  # study ...
    "gelloforce.app.commands.serve",  # serve
)


class CommandError(Exception):
    """A user-facing failure: printed without a traceback, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gelloforce",
        description="Force-feedback GELLO teleoperation, recording, ACT training and user studies.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            # Only tolerate the command module itself being absent, never a missing
            # dependency inside it: that must surface as a real error.
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # MuJoCo picks its OpenGL backend when first imported (the verbs import it lazily,
    # after this): EGL renders offscreen on a headless, CPU-only machine, and children
    # (the control process, training jobs, Ray workers) inherit it. A value set wins.
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # inside the try: a closed pipe surfaces here, not at exit
        return code
    except CommandError as exc:
        print(f"gelloforce {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (`gelloforce dataset info --json | head`): not an error worth
        # a traceback. Point stdout at /dev/null so the interpreter's final flush is quiet
        # (the recipe of Python's signal module documentation).
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell reports for a command killed by it


if __name__ == "__main__":
    # Run as `python -m app.cli` this module is `__main__`, a second copy of app.cli:
    # a CommandError raised by a command module would be the *other* class and escape
    # the handler. Delegate to the importable module so there is only one.
    from gelloforce.app.cli import main as _main

    sys.exit(_main())
