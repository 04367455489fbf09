"""``guidedrl`` command line: train, eval, plot, study, report, eval-driving, drive-video.

Each subcommand lives in one module of this package (:mod:`.train`, :mod:`.study`,
:mod:`.driving`) that adds its parser and sets ``func(ns, argv) -> exit status``; this
module parses, dispatches and turns errors into one line ``guidedrl <command>: error:
...`` with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import typing

from guidedrl.errors import GuidedRLError

EXIT_USAGE = 2


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> typing.NoReturn:  # one line, no usage dump
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from guidedrl.cli import driving, study, train

    parser = Parser(
        prog="guidedrl",
        description="Guided SAC and baselines for partially observable continuous control.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in (train, study, driving):
        module.add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    import warnings

    # -v4 MuJoCo tasks are our deliberate default (the original's observation layout);
    # Gymnasium's "out of date" notice on every make() would bury the real messages.
    warnings.filterwarnings("ignore", message=r".*is out of date", category=DeprecationWarning)
    argv = list(sys.argv[1:] if argv is None else argv)
    ns = build_parser().parse_args(argv)
    from guidedrl.training.signals import RunInterrupted

    try:
        return ns.func(ns, argv)
    except RunInterrupted as e:
        print(f"guidedrl {ns.command}: {e}", file=sys.stderr)
        return e.exit_code
    except GuidedRLError as e:
        print(f"guidedrl {ns.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"guidedrl {ns.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
