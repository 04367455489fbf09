"""``guidedrl train``, ``guidedrl eval`` and ``guidedrl plot``.

Flags of ``train`` come from :func:`guidedrl.config.reflect.flags`: a field
``batch_size`` becomes ``--batch-size`` and its docstring the help text; fields of the
algorithm sections (``alpha``, ``policy-delay``, ``imitation``, ...) have no prefix.
"""

from __future__ import annotations

import argparse
import typing
from typing import Any, Literal

from guidedrl.config import flag
from guidedrl.errors import GuidedRLError, check_count


def _add_flag(group, f) -> None:
    from guidedrl.config.reflect import Flag

    assert isinstance(f, Flag)
    kwargs: dict[str, Any] = {"dest": f.dest, "default": argparse.SUPPRESS}
    tp, origin, args = f.type, typing.get_origin(f.type), typing.get_args(f.type)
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
    help = f.help + _EXTRA_HELP.get(f.name, lambda: "")()
    if f.default is not None:  # a None default depends on other flags: the text says how
        shown = " ".join(map(str, f.default)) if isinstance(f.default, tuple) else f.default
        help += f" (default: {shown})"
    group.add_argument(flag(f.name), help=help, **kwargs)


def _env_ids() -> str:
    from guidedrl.envs import LAYOUTS, MEMORY_ID
    from guidedrl.envs.driving.register import DRIVING_IDS_V0, DRIVING_IDS_V1, DRIVING_IDS_V2

    return (
        f" Partially observable MuJoCo tasks: guidedrl/POMDP-<task>-v4|v5 for "
        f"{', '.join(LAYOUTS)}; the pedestrian-crossing task: {' and '.join(DRIVING_IDS_V2)} "
        f"(learnable, near misses priced by speed: full, partial), "
        f"{' and '.join(DRIVING_IDS_V1)} (learnable) and {' and '.join(DRIVING_IDS_V0)} "
        f"(as first built); "
        f"a memory test: {MEMORY_ID}."
    )


# What a flag's help adds to its field's docstring (facts kept where they are stated).
_EXTRA_HELP = {"env": _env_ids}


def add_config_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per configurable field, grouped by section."""
    from guidedrl.config import TrainConfig
    from guidedrl.config.reflect import flags, sections

    groups = {None: parser.add_argument_group(TrainConfig.__name__)}
    for name, cls in sections().items():
        groups[name] = parser.add_argument_group(f"{name} ({(cls.__doc__ or '').strip()})")
    for f in flags().values():
        _add_flag(groups[f.section], f)


def config_from_args(ns: argparse.Namespace):
    """A TrainConfig from the flags that were given (others keep their defaults), through
    the one builder (:func:`guidedrl.config.config_from_flags`). A flag of an algorithm
    section that the chosen ``--algo`` does not read is an error, not a silent no-op."""
    from guidedrl.config import config_from_flags
    from guidedrl.config.reflect import flags

    given = {f.name: getattr(ns, f.dest) for f in flags().values() if f.dest in vars(ns)}
    return config_from_flags(given, spell=flag)


def add_parsers(sub) -> None:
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
    add_config_flags(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser(
        "eval",
        help="evaluate a run's saved policy",
        description="Reload RUN_DIR/policy.safetensors and run deterministic "
        "episodes on the run's environment.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument(
        "--eval-episodes",
        "--episodes",  # the earlier spelling, kept: in train it is the training budget
        dest="episodes",
        type=int,
        default=10,
        help="evaluation episodes (default: 10; --episodes is the same flag)",
    )
    p.add_argument("--seed", type=int, default=12345, help="first reset seed (default: 12345)")
    p.add_argument("--env", default=None, help="environment id (default: the run's)")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser(
        "video",
        help="record one episode of a run's saved policy as a GIF",
        description="Reload RUN_DIR/policy.safetensors, drive one deterministic episode of "
        "the run's environment (reset --seed) and save what it rendered as a GIF: what "
        "the policy does, not only its return. MuJoCo renders offscreen (MUJOCO_GL, "
        "default egl).",
    )
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", required=True, help="output .gif file")
    p.add_argument(
        "--seed", type=int, default=12345, help="reset seed (default: 12345, eval's first)"
    )
    p.add_argument("--steps", type=int, default=300, help="at most this many steps (default: 300)")
    p.add_argument("--every", type=int, default=2, help="keep every N-th frame (default: 2)")
    p.add_argument(
        "--size", default="320x240", help="frame WIDTHxHEIGHT of a MuJoCo task (default: 320x240)"
    )
    p.set_defaults(func=cmd_video)

    p = sub.add_parser(
        "plot",
        help="plot learning curves of run directories",
        description="Evaluation return vs. environment steps; runs that share "
        "env and algorithm are averaged with a shaded std.",
    )
    p.add_argument("run_dirs", metavar="RUN_DIR", nargs="+")
    p.add_argument("--out", default="curves.png", help="output PNG (default: curves.png)")
    p.set_defaults(func=cmd_plot)


def cmd_train(ns: argparse.Namespace, argv: list[str]) -> int:
    from guidedrl.config.reflect import flags

    if "resume" in ns:
        given = [f.name for f in flags().values() if f.dest in vars(ns) and f.name != "progress"]
        if given:
            drop = ", ".join(sorted(flag(k) for k in given))
            raise GuidedRLError(
                f"--resume takes its settings from the run's config.json; drop {drop}"
            )
        from guidedrl.training import resume

        run = resume(ns.resume)
    else:
        cfg = config_from_args(ns)
        from guidedrl.training import train

        run = train(cfg)
    print(f"run written to {run}")
    return 0


def cmd_eval(ns: argparse.Namespace, argv: list[str]) -> int:
    from pathlib import Path

    import numpy as np

    from guidedrl.config import check_env_id
    from guidedrl.deploy import load_policy
    from guidedrl.envs import make
    from guidedrl.training.evaluation import evaluate

    check_count("--eval-episodes (--episodes)", ns.episodes)
    run = Path(ns.run_dir)
    if not run.is_dir():
        raise GuidedRLError(f"run directory not found: {run}")
    policy = load_policy(run)
    env_id = ns.env or policy.env_id
    if env_id is None:
        raise GuidedRLError(f"{run}: cannot tell the environment; pass --env")
    if env_id == policy.env_id:
        env = policy.make_env()  # a run's own module that cannot be imported: say which file
    else:
        check_env_id(env_id)
        env = make(env_id)
    seeds = [ns.seed + i for i in range(ns.episodes)]
    result = evaluate(policy, env, seeds)
    shown = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}-{seeds[-1]}"
    print(
        f"{env_id}: mean return {result.mean:.2f} ± {np.std(result.returns):.2f} "
        f"over {ns.episodes} episodes (min {result.returns.min():.2f}, "
        f"max {result.returns.max():.2f}; reset {shown})"
    )
    last = _last_evaluation(run)
    if last:
        print(
            f"progress.csv's last evaluation ({last}) ran other episodes (reset seeds drawn "
            "from the run's seed and step), so its mean differs from this one by their spread"
        )
    return 0


def cmd_video(ns: argparse.Namespace, argv: list[str]) -> int:
    import os
    import re
    import sys
    from pathlib import Path

    from guidedrl.video import check_gif_path, episode_frames, write_gif

    check_count("--seed", ns.seed, minimum=0)
    check_count("--steps", ns.steps)
    check_count("--every", ns.every)
    check_gif_path(ns.out)
    size = re.fullmatch(r"([1-9]\d{1,3})x([1-9]\d{1,3})", ns.size)
    if size is None:
        raise GuidedRLError(f"--size must be WIDTHxHEIGHT such as 320x240, got {ns.size!r}")
    run = Path(ns.run_dir)
    if not run.is_dir():
        raise GuidedRLError(f"run directory not found: {run}")
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo's renderer is first made
    from guidedrl.deploy import load_policy

    policy = load_policy(run)
    width, height = map(int, size.groups())
    try:  # a MuJoCo task: its frame size, and its camera that follows the body where the
        # model has one ("track": HalfCheetah, Hopper, Walker2d, Swimmer; else the fixed one)
        env = policy.make_env(
            render_mode="rgb_array", width=width, height=height, camera_name="track"
        )
    except GuidedRLError:  # a task that takes no frame size: the driving task, Pendulum
        env = policy.make_env(render_mode="rgb_array")
    try:  # a first frame: no OpenGL for the backend is one line, not a traceback
        env.reset(seed=ns.seed)
        env.render()
    except Exception as e:
        first = str(e).splitlines()[0] if str(e) else ""
        sys.unraisablehook = lambda _: None  # the half-made context's destructors fail too
        raise GuidedRLError(
            f"cannot render {policy.env_id} ({type(e).__name__}: {first}); a MuJoCo task "
            f"renders offscreen through MUJOCO_GL (now {os.environ['MUJOCO_GL']}): set it "
            "to a backend whose libraries are installed (egl, osmesa)"
        ) from None
    frames, info = episode_frames(env, policy, ns.seed, max_steps=ns.steps, every=ns.every)
    fps = env.metadata.get("render_fps", 10) / ns.every  # real time
    n = write_gif(frames, ns.out, fps=fps)
    print(
        f"{n} frames written to {ns.out} ({policy.env_id}, reset seed {ns.seed}): return "
        f"{info['return']:.2f} over {info['steps']} steps"
    )
    return 0


def _last_evaluation(run) -> str | None:
    """``step 30,000: 8383.12 over 10 episodes`` from ``run``'s progress.csv, if any."""
    from guidedrl.experiments.runs import read_run

    try:
        progress = read_run(run).progress
    except GuidedRLError:
        return None
    if not len(progress["step"]):
        return None
    row = {k: v[-1] for k, v in progress.items()}
    text = f"step {int(row['step']):,}: {row['eval_return_mean']:.2f}"
    if "eval_return_std" in row:
        text += f" ± {row['eval_return_std']:.2f}"
    return text


def cmd_plot(ns: argparse.Namespace, argv: list[str]) -> int:
    from guidedrl.experiments.plots import plot_runs

    path = plot_runs(ns.run_dirs, ns.out)
    print(f"learning curves written to {path}")
    return 0
