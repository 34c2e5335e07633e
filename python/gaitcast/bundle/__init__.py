"""Model bundles without torch: the manifest (written and checked), quantised weights, and the choice
of precision. The torch -> ONNX side of exporting lives in gaitcast.training.export."""
