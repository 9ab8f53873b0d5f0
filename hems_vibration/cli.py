"""``hems-vibration`` command line: one dispatcher, one module per subcommand.

Each subcommand lives in :mod:`hems_vibration.commands.<module>` and exposes
``HELP: str``, ``add_arguments(parser)`` and ``run(args) -> int``. Modules are
imported only when their subcommand runs, so ``hems-vibration rate`` never pays
for rclpy or matplotlib it does not use.

Exit codes: 0 success, 2 bad input (one line naming file, field and value),
1 anything else (one line; the traceback only with ``--debug``), 130 Ctrl-C.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from hems_vibration.errors import InputError
from hems_vibration.threads import limit_blas_threads

# subcommand -> module under hems_vibration.commands
SUBCOMMANDS: dict[str, str] = {
    "rate": "rate",
    "weightings": "weightings",
    "import": "import_bag",
    "import-model": "import_model",
    "synth-flight": "synth_flight",
    "rank": "rank",
    "replay": "replay",
    "graph": "graph",
    "monitor": "monitor",
}


def _load(module: str):
    return importlib.import_module(f"hems_vibration.commands.{module}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hems-vibration",
        description="Cabin vibration rating and layout optimisation for HEMS helicopters.",
    )
    parser.add_argument("--debug", action="store_true",
                        help="print the Python traceback of an unexpected error (exit 1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in SUBCOMMANDS.items():
        if only is not None and name != only:
            sub.add_parser(name, help="(see hems-vibration %s --help)" % name)
            continue
        try:
            mod = _load(module)
        except ModuleNotFoundError as exc:
            if exc.name != f"hems_vibration.commands.{module}":
                raise
            continue  # subcommand not built yet
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        # also after the subcommand; SUPPRESS keeps a --debug given before it
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
        mod.add_arguments(p)
        p.set_defaults(_module=mod)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # before a command module imports numpy: one BLAS thread (hems_vibration.threads says why)
    limit_blas_threads()
    process_entry = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(only=first if first in SUBCOMMANDS else None)
    args = parser.parse_args(argv)
    # the process's own entry point (console script), not a caller in-process: what may end the
    # process on its own (the DDS teardown deadline of hems_vibration.nodes.teardown)
    args.process_entry = process_entry
    mod = getattr(args, "_module", None)
    if mod is None:
        parser.print_help()
        return 2
    try:
        return int(mod.run(args) or 0)
    except InputError as exc:
        print(f"hems-vibration {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # the reader went away (`rank | head`): stop without a message and with the status a
        # tool killed by SIGPIPE has (128 + 13), as cat does; stdout goes to /dev/null so the
        # interpreter's final flush cannot raise a second time.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, not a traceback
        if args.debug:
            traceback.print_exc()
        print(f"hems-vibration {args.command}: unexpected error: {type(exc).__name__}: {_one_line(exc)}"
              + ("" if args.debug else " (run with --debug for the traceback)"), file=sys.stderr)
        return 1


def _one_line(exc: BaseException) -> str:
    # a YAML or rosbags message may span lines; the contract is one line per error
    return " ".join(str(exc).split()) or type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
