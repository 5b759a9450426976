"""`python -m agents.export`: a trained steering policy as an ONNX file.

    python -m agents.export RUN_DIR --out policy.onnx            # the run's model
    python -m agents.export RUN_DIR/best_model.zip --out best.onnx

The graph, its inputs and outputs: `agents.deployment.onnx_graph`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from agents.deployment.onnx_graph import export


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.export",
                                     description="Export a trained policy to ONNX.")
    parser.add_argument("path", help="run folder or model file (.zip, .npz) inside one")
    parser.add_argument("--out", default="policy.onnx", help="ONNX file to write")
    args = parser.parse_args(argv)
    try:
        out = export(args.path, args.out)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
