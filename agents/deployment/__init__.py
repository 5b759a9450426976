"""Deployment of trained policies: the ONNX graph for a guidance computer (`onnx_graph`)."""
