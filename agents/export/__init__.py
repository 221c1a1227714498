"""Export of trained policies for a control unit: ONNX graphs (:mod:`~agents.export.onnx`, full
state; :mod:`~agents.export.sensors`, the Kalman filter inside the graph) built from
:mod:`~agents.export.graph`, with numpy equivalents."""
