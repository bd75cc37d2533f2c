"""Policy execution: the ONNX runner and action decoding."""
