"""Single-node ONNX models (input window (1, 8, 1200)) for tests/runtime/ort_alloc_probe.cpp: which op
allocates how much per Run() (docs/bundle.md). Usage: python tests/runtime/ort_alloc_ops.py OUTDIR
then run the probe on each OUTDIR/op_*.onnx with C=8 L=1200 one; compare an op with its *_ref (the Reshape before it)."""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto as T
from onnx import helper as h
from onnx import numpy_helper as nh

os.makedirs(sys.argv[1], exist_ok=True)
os.chdir(sys.argv[1])
C,L=8,1200
X=h.make_tensor_value_info("window",T.FLOAT,[1,C,L])
def model(name, nodes, inits, out_shape, out="y", domain=False):
    g=h.make_graph(nodes,name,[X],[h.make_tensor_value_info(out,T.FLOAT,out_shape)],inits)
    ops=[h.make_opsetid("",17)]+([h.make_opsetid("com.microsoft",1)] if domain else [])
    m=h.make_model(g,opset_imports=ops); onnx.save(m,f"op_{name}.onnx")
r=np.random.default_rng(0)
model("Identity",[h.make_node("Identity",["window"],["y"])],[],[1,C,L])
model("Identity2",[h.make_node("Identity",["window"],["a"]),h.make_node("Identity",["a"],["y"])],[],[1,C,L])
model("Relu",[h.make_node("Relu",["window"],["y"])],[],[1,C,L])
model("LeakyRelu",[h.make_node("LeakyRelu",["window"],["y"],alpha=0.2)],[],[1,C,L])
model("AddBcast",[h.make_node("Add",["window","b"],["y"])],[nh.from_array(r.standard_normal((C,1)).astype(np.float32),"b")],[1,C,L])
model("AddSame",[h.make_node("Add",["window","window"],["y"])],[],[1,C,L])
model("Reshape",[h.make_node("Reshape",["window","s"],["y"])],[nh.from_array(np.array([C,L,1]),"s")],[C,L,1])
model("MatMul",[h.make_node("MatMul",["S","window"],["y"])],[nh.from_array(r.standard_normal((C,C)).astype(np.float32),"S")],[1,C,L])
model("Slice",[h.make_node("Slice",["window","st","en","ax"],["y"])],[nh.from_array(np.array([0]),"st"),nh.from_array(np.array([1000]),"en"),nh.from_array(np.array([2]),"ax")],[1,C,1000])
model("Concat",[h.make_node("Concat",["window","window"],["y"],axis=2)],[],[1,C,2*L])
model("ReduceMax",[h.make_node("Reshape",["window","s"],["a"]),h.make_node("ReduceMax",["a"],["y"],axes=[2],keepdims=0)],[nh.from_array(np.array([C,240,5]),"s")],[C,240])
model("ReduceMax_only_ref",[h.make_node("Reshape",["window","s"],["y"])],[nh.from_array(np.array([C,240,5]),"s")],[C,240,5])
model("Pad",[h.make_node("Pad",["window","p"],["y"])],[nh.from_array(np.array([0,0,0,0,0,5]),"p")],[1,C,L+5])
model("Gemm",[h.make_node("Reshape",["window","s"],["a"]),h.make_node("Gemm",["a","W","b"],["y"],transB=1)],[nh.from_array(np.array([1,C*L]),"s"),nh.from_array(r.standard_normal((50,C*L)).astype(np.float32),"W"),nh.from_array(np.zeros(50,np.float32),"b")],[1,50])
model("Gemm_ref",[h.make_node("Reshape",["window","s"],["y"])],[nh.from_array(np.array([1,C*L]),"s")],[1,C*L])
model("Conv",[h.make_node("Conv",["window","W","b"],["y"])],[nh.from_array(r.standard_normal((16,C,6)).astype(np.float32),"W"),nh.from_array(np.zeros(16,np.float32),"b")],[1,16,L-5])
model("MaxPool",[h.make_node("MaxPool",["window"],["y"],kernel_shape=[5],strides=[5])],[],[1,C,L//5])
model("BatchNorm",[h.make_node("BatchNormalization",["window","g","be","m","v"],["y"])],[nh.from_array(np.ones(C,np.float32),n) for n in ("g","be","m","v")],[1,C,L])
model("Atan",[h.make_node("Atan",["window"],["y"])],[],[1,C,L])
model("Transpose",[h.make_node("Transpose",["window"],["y"],perm=[0,2,1])],[],[1,L,C])
model("MatMul2D",[h.make_node("Reshape",["window","s"],["a"]),h.make_node("MatMul",["S","a"],["y"])],[nh.from_array(np.array([C,L]),"s"),nh.from_array(r.standard_normal((C,C)).astype(np.float32),"S")],[C,L])
model("MatMul2D_ref",[h.make_node("Reshape",["window","s"],["y"])],[nh.from_array(np.array([C,L]),"s")],[C,L])
model("MatMul3Dx2D",[h.make_node("Reshape",["window","s"],["a"]),h.make_node("MatMul",["a","W"],["y"])],[nh.from_array(np.array([C,240,5]),"s"),nh.from_array(r.standard_normal((5,80)).astype(np.float32),"W")],[C,240,80])
