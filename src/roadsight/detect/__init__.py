"""Chapter 3's still-image detector, one job per module.

backbones / trunks (named feature taps), anchors (k-means shapes, anchor grid), head
(3×3 prediction convs, same-stride taps fused), matcher, loss (eq. 3.2–3.6 + background),
postprocess (threshold, top-k, per-class NMS), model (``Detector`` and ``build_from_config``),
config (dataclasses; presets in ``configs/detect``), train (on ``core.trainer.fit``),
evaluate (official KITTI protocol), predictor / predict (PyTorch or ONNX Runtime), export
(ONNX fp32 / INT8) and int8_graph (its graph rewrites), gallery (error gallery), profile
(parameters, GFLOPs), bench.
"""
