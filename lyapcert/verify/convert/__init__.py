"""Models from elsewhere as CasADi functions (:func:`lyapcert.verify.from_torch`, :func:`lyapcert.verify.from_onnx`)."""
