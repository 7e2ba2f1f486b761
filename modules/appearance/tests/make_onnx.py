#!/usr/bin/env python3
"""Writes a small ONNX network for the tests of the onnx holistic descriptor:
   input float [1, C, H, W] -> AveragePool (k x k, stride k) -> Flatten -> output [1, C*H/k*W/k].
Its output is known in closed form (block means of the input), so the test can check what
Orbis computes through OpenCV's DNN module.
usage: make_onnx.py OUT.onnx CHANNELS HEIGHT WIDTH KERNEL"""
import sys

import onnx
from onnx import TensorProto, helper

out, c, h, w, k = sys.argv[1], *map(int, sys.argv[2:6])
x = helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, c, h, w])
y = helper.make_tensor_value_info("descriptor", TensorProto.FLOAT, [1, c * (h // k) * (w // k)])
nodes = [
    helper.make_node("AveragePool", ["image"], ["pooled"], kernel_shape=[k, k], strides=[k, k]),
    helper.make_node("Flatten", ["pooled"], ["descriptor"], axis=1),
]
graph = helper.make_graph(nodes, "orbis_test_pool", [x], [y])
model = helper.make_model(graph, producer_name="orbis tests", opset_imports=[helper.make_opsetid("", 11)])
model.ir_version = 6
onnx.checker.check_model(model)
onnx.save(model, out)
