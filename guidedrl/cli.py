"""``guidedrl`` command line: ``train``, ``eval``, ``plot``, ``study``, ``report``,
``eval-driving``, ``drive-video``.

Flags of ``train`` are generated from :class:`guidedrl.config.TrainConfig` (and the
nested algorithm configs, whose fields are flattened without a prefix): a field
``batch_size`` becomes ``--batch-size``, its docstring becomes the help text. User
errors print one line ``guidedrl: error: ...`` and exit with status 2.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import sys
import types
import typing
from functools import cache
from typing import Any, Literal

from guidedrl.errors import GuidedRLError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> typing.NoReturn:  # one line, no usage dump
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


@cache
def field_docs(cls: type) -> dict[str, str]:
    """Docstrings written under dataclass fields (the string literal after each field)."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _add_field(group, cls: type, f: dataclasses.Field, dest: str) -> None:
    hints = typing.get_type_hints(cls)
    tp = hints[f.name]
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    help_ = field_docs(cls).get(f.name, "")
    kwargs: dict[str, Any] = {"dest": dest, "default": argparse.SUPPRESS}
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    optional = origin in (typing.Union, types.UnionType) and type(None) in args
    if optional:
        tp = next(a for a in args if a is not type(None))
        origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is bool:
        kwargs["action"] = argparse.BooleanOptionalAction
    elif origin is Literal:
        kwargs["choices"] = list(args)
        kwargs["metavar"] = "{" + ",".join(args) + "}"
    elif origin is tuple:
        kwargs["type"] = args[0]
        kwargs["nargs"] = "+"
        kwargs["metavar"] = "N"
    elif tp in (int, float, str):
        kwargs["type"] = tp
        kwargs["metavar"] = {int: "N", float: "X", str: "STR"}[tp]
    else:
        raise TypeError(f"no CLI mapping for field {f.name}: {tp}")
    shown = " ".join(map(str, default)) if isinstance(default, tuple) else default
    group.add_argument(_flag(f.name), help=f"{help_} (default: {shown})", **kwargs)


def add_config_flags(parser: argparse.ArgumentParser, cls: type) -> None:
    """Add one flag per field of ``cls``; nested dataclass fields are flattened."""
    main = parser.add_argument_group(cls.__name__)
    for f in dataclasses.fields(cls):
        sub = typing.get_type_hints(cls)[f.name]
        if dataclasses.is_dataclass(sub):
            group = parser.add_argument_group(f"{f.name} ({(sub.__doc__ or '').strip()})")
            for g in dataclasses.fields(sub):
                _add_field(group, sub, g, f"{f.name}.{g.name}")
        else:
            _add_field(main, cls, f, f.name)


def config_from_args(cls: type, ns: argparse.Namespace) -> Any:
    """Build ``cls`` from the flags that were given (others keep their defaults).

    A flag of an algorithm section that the chosen ``--algo`` does not read is an error,
    not a silent no-op.
    """
    from guidedrl.config import ALGOS, SECTIONS

    given = vars(ns)
    algo = given.get("algo", "sac")
    if algo in ALGOS:
        for dest in given:
            section, _, name = dest.partition(".")
            if name and section not in SECTIONS[algo]:
                users = [a for a in ALGOS if section in SECTIONS[a]]
                raise GuidedRLError(
                    f"{_flag(name)} applies to --algo {' or '.join(users)}, not --algo {algo}"
                )
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        sub = typing.get_type_hints(cls)[f.name]
        if dataclasses.is_dataclass(sub):
            sub_kwargs = {
                g.name: given[f"{f.name}.{g.name}"]
                for g in dataclasses.fields(sub)
                if f"{f.name}.{g.name}" in given
            }
            kwargs[f.name] = sub(**sub_kwargs)
        elif f.name in given:
            value = given[f.name]
            kwargs[f.name] = tuple(value) if isinstance(value, list) else value
    return cls(**kwargs)


def build_parser() -> argparse.ArgumentParser:
    from guidedrl.config import TrainConfig

    parser = _Parser(prog="guidedrl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser(
        "train",
        help="train one run",
        description="Train one run; writes config.json, progress.csv, tb/ and "
        "policy.safetensors under --out.",
    )
    p.add_argument(
        "--resume",
        metavar="RUN_DIR",
        default=argparse.SUPPRESS,
        help="continue RUN_DIR from its latest complete checkpoint (its "
        "config.json gives every other setting)",
    )
    add_config_flags(p, TrainConfig)

    p = sub.add_parser(
        "eval",
        help="evaluate a run's saved policy",
        description="Reload RUN_DIR/policy.safetensors and run deterministic "
        "episodes on the run's environment.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--episodes", type=int, default=10, help="episodes (default: 10)")
    p.add_argument("--seed", type=int, default=12345, help="first reset seed (default: 12345)")
    p.add_argument("--env", default=None, help="environment id (default: the run's)")

    p = sub.add_parser(
        "plot",
        help="plot learning curves of run directories",
        description="Evaluation return vs. environment steps; runs that share "
        "env and algorithm are averaged with a shaded std.",
    )
    p.add_argument("run_dirs", metavar="RUN_DIR", nargs="+")
    p.add_argument("--out", default="curves.png", help="output PNG (default: curves.png)")

    from guidedrl import driving_cli, study_cli

    study_cli.add_parsers(sub)
    driving_cli.add_parsers(sub)
    return parser


def _cmd_train(ns: argparse.Namespace) -> int:
    from guidedrl.config import TrainConfig
    from guidedrl.runtime import configure_threads

    given = {k for k in vars(ns) if k not in ("command", "resume", "progress")}
    if "resume" in ns:
        if given:
            flags = ", ".join(sorted(_flag(k.rpartition(".")[2]) for k in given))
            raise GuidedRLError(
                f"--resume takes its settings from the run's config.json; drop {flags}"
            )
        from guidedrl.train import resume

        run = resume(ns.resume)
    else:
        cfg = config_from_args(TrainConfig, ns)
        configure_threads(cfg.threads)
        from guidedrl.train import train

        run = train(cfg)
    print(f"run written to {run}")
    return 0


def _cmd_eval(ns: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import gymnasium as gym
    import numpy as np

    from guidedrl.config import check_env_id
    from guidedrl.evaluation import evaluate
    from guidedrl.policy import Policy

    if ns.episodes <= 0:
        raise GuidedRLError(f"--episodes must be a positive integer, got {ns.episodes}")
    run = Path(ns.run_dir)
    if not run.is_dir():
        raise GuidedRLError(f"run directory not found: {run}")
    policy = Policy.load(run / "policy.safetensors")
    env_id = ns.env or policy.meta.get("env")
    if env_id is None and (run / "config.json").is_file():
        env_id = json.loads((run / "config.json").read_text()).get("env")
    if env_id is None:
        raise GuidedRLError(f"{run}: cannot tell the environment; pass --env")
    check_env_id(env_id)
    env = gym.make(env_id)
    result = evaluate(policy, env, [ns.seed + i for i in range(ns.episodes)])
    print(
        f"{env_id}: mean return {result.mean:.2f} ± {np.std(result.returns):.2f} "
        f"over {ns.episodes} episodes (min {result.returns.min():.2f}, "
        f"max {result.returns.max():.2f})"
    )
    return 0


def _cmd_plot(ns: argparse.Namespace) -> int:
    from guidedrl.plotting import plot_runs

    path = plot_runs(ns.run_dirs, ns.out)
    print(f"learning curves written to {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    import warnings

    # -v4 MuJoCo tasks are our deliberate default (the original's observation layout);
    # Gymnasium's "out of date" notice on every make() would bury the real messages.
    warnings.filterwarnings("ignore", message=r".*is out of date", category=DeprecationWarning)
    parser = build_parser()
    ns = parser.parse_args(argv)
    commands = {"train": _cmd_train, "eval": _cmd_eval, "plot": _cmd_plot}
    if hasattr(ns, "func"):  # study, report, eval-driving, drive-video
        # Their command line, for records such as a study's commands.txt. (Not for train:
        # its namespace holds only the flags given, which --resume checks.)
        ns.argv = list(sys.argv[1:] if argv is None else argv)
        commands[ns.command] = ns.func
    from guidedrl.train import RunInterrupted

    try:
        return commands[ns.command](ns)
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
