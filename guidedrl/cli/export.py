"""``guidedrl export``: the control actor of a run as a model another runtime can load
(:mod:`guidedrl.export`; ``docs/deploy.md``)."""

from __future__ import annotations

from pathlib import Path


def add_parsers(sub) -> None:
    from guidedrl.export import EXPORT_FORMATS

    p = sub.add_parser(
        "export",
        help="export a run's control actor (ONNX)",
        description="Write RUN_DIR's deterministic control actor as an ONNX graph (input: "
        "the policy's own input vector; output: the action in the environment's units) "
        "and its input layout as JSON beside it (OUT with .json). Needs the export "
        "extra: pip install 'guidedrl[export]'.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory or a policy file")
    p.add_argument(
        "--format", choices=EXPORT_FORMATS, default="onnx", help="model format (default: onnx)"
    )
    p.add_argument("--out", default=None, help="the model file (default: RUN_DIR/policy.onnx)")
    p.set_defaults(func=cmd_export)


def cmd_export(ns, argv) -> int:
    from guidedrl.export import export_onnx

    src = Path(ns.run_dir)
    out = Path(ns.out) if ns.out else (src if src.is_dir() else src.parent) / "policy.onnx"
    model, layout = export_onnx(src, out)
    print(f"wrote {model} and {layout}")
    return 0
