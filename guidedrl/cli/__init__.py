"""``guidedrl`` command line: train, eval, plot, study, report, eval-driving, drive-video,
export.

Each subcommand lives in one module of this package (:mod:`.train`, :mod:`.study`,
:mod:`.driving`) that adds its parser and sets ``func(ns, argv) -> exit status``; this
module parses, dispatches and turns errors into one line ``guidedrl <command>: error:
...`` with exit status 2.
"""

from __future__ import annotations

import argparse
import difflib
import sys
import typing

from guidedrl.errors import GuidedRLError

EXIT_USAGE = 2


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> typing.NoReturn:  # one line, no usage dump
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from guidedrl.cli import driving, export, study, train

    parser = Parser(
        prog="guidedrl",
        description="Guided SAC and baselines for partially observable continuous control.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in (train, study, driving, export):
        module.add_parsers(sub)
    return parser


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


def unrecognized(parser: argparse.ArgumentParser, extras: list[str]) -> str:
    """The error for arguments ``parser`` does not know, with the closest flag of the
    same parser suggested for a mistyped one (``--histroy`` -> ``--history``)."""
    flags = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
    for arg in extras:
        name = arg.split("=", 1)[0]
        if name.startswith("--"):
            close = difflib.get_close_matches(name, flags, n=2, cutoff=0.6)
            hint = f"; did you mean {' or '.join(close)}?" if close else ""
            return f"unrecognized flag {name}{hint} (see {parser.prog} --help)"
    return f"unrecognized arguments: {' '.join(extras)}"


def parse(argv: list[str]) -> argparse.Namespace:
    """Parse ``argv``; an unknown or mistyped flag is reported by its subcommand."""
    parser = build_parser()
    ns, extras = parser.parse_known_args(argv)
    if extras:
        sub = _subparser(parser, ns.command)
        sub.error(unrecognized(sub, extras))
    return ns


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ns = parse(argv)
    from guidedrl.runtime import hold_warnings, release_warnings
    from guidedrl.training.signals import RunInterrupted

    hold_warnings()  # printed once a run starts or the command ends; dropped by an error
    try:
        code = ns.func(ns, argv)
    except RunInterrupted as e:
        release_warnings()
        print(f"guidedrl {ns.command}: {e}", file=sys.stderr)
        return e.exit_code
    except GuidedRLError as e:
        release_warnings(drop=True)
        print(f"guidedrl {ns.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        release_warnings()
        print(f"guidedrl {ns.command}: interrupted", file=sys.stderr)
        return 130
    release_warnings()
    return code


if __name__ == "__main__":
    sys.exit(main())
