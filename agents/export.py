"""`python -m agents.export`: a trained steering policy as an ONNX file.

    python -m agents.export RUN_DIR --out policy.onnx            # the run's model
    python -m agents.export RUN_DIR/best_model.zip --out best.onnx
    python -m agents.export apg_field --out apg_field.onnx       # a shipped agent

The graph, its inputs and outputs: `agents.deployment.controller`; the state inputs at the
start of a row: `agents.deployment.onnx_graph.start_inputs`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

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
    print(describe(out))
    return 0


def describe(path: Any) -> str:
    """What the exported file holds: its source, task, inputs and outputs (name, type, shape;
    N the batch of envs), for the command's output."""
    import onnx

    model = onnx.load(str(path))
    meta = {p.key: p.value for p in model.metadata_props}

    def tensors(values: Any) -> str:
        shown = []
        for v in values:
            dims = [d.dim_param or str(d.dim_value) for d in v.type.tensor_type.shape.dim]
            kind = onnx.helper.tensor_dtype_to_np_dtype(v.type.tensor_type.elem_type)
            shown.append(f"{v.name} {kind}[{', '.join(dims)}]")
        return ", ".join(shown)

    return (f"wrote {path} ({meta.get('source')}, {meta.get('env_id')}, a command every "
            f"{meta.get('ctrl_dt_s')} s)\n  inputs: {tensors(model.graph.input)}\n"
            f"  outputs: {tensors(model.graph.output)}\n  the observation layout: the model's "
            f"metadata; the state inputs at the start of a row: "
            f"agents.deployment.onnx_graph.start_inputs")


if __name__ == "__main__":
    sys.exit(main())
