"""`python -m agents.export`: a trained steering policy as an ONNX file.

    python -m agents.export RUN_DIR --out policy.onnx            # the run's model
    python -m agents.export RUN_DIR/best_model.zip --out best.onnx
    python -m agents.export apg_field --out apg_field.onnx       # a shipped agent

The graph, its inputs and outputs: `agents.deployment.onnx_graph`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from agents.common.cli import HelpFormatter, add_out, fail
from agents.deployment.onnx_graph import export
from agents.evaluation.policies import SHIPPED_NAMES


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m agents.export",
                                     description="Export a trained policy to ONNX.",
                                     formatter_class=HelpFormatter)
    parser.add_argument("path", help="a shipped agent's name (" + ", ".join(SHIPPED_NAMES)
                        + "), a run folder or a model file (.zip, .npz) inside one")
    add_out(parser, "policy.onnx", "ONNX file to write")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        out = export(args.path, args.out)
    except (ValueError, FileNotFoundError) as err:
        return fail(err)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
