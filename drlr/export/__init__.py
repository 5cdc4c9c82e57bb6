"""``drlr export``: a trained policy as one standalone ONNX or TorchScript file: plain torch copies of
the nets (:mod:`~drlr.export.nets`), the observation inputs (:mod:`~drlr.export.inputs`) and the writer
(:mod:`~drlr.export.writer`)."""
