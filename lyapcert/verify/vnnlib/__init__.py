"""VNN-LIB properties of ONNX networks: parse (the strict reader), bounds (sound lower bounds of
the output constraints), search (input-split branch and bound and the counterexample search),
proof (``verify_onnx`` and its :class:`~lyapcert.verify.vnnlib.proof.VnnlibResult`)."""
