#!/usr/bin/env python3
"""Builds the tiny random-weight ONNX stand-ins of the issue-12 perception chain.

Run:  /tmp/i12/venv/bin/python models/tiny/make_tiny.py     (then models/tiny/reference.py)
Needs numpy, Pillow, onnx, onnxruntime (+ tokenizers and models/all-minilm-l6-v2/tokenizer.json
for tuning the detector on the fixture captions).

Writes, in models/tiny/: fixtures/*.png, tagger.onnx, detector.onnx, sam2_encoder.onnx,
sam2_decoder.onnx, clip_image.onnx, tag_list.txt, tag_thresholds.txt, bad/*.onnx.
Graph input/output names, ranks and dtypes are those of the contract (SPEC issue 12); the
weights are seeded random numbers; a few biases are tuned on the fixtures so that every
post-processing branch is exercised and no decision sits close to its threshold.
Opset 17, IR version 8.
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto as TP, helper as oh, numpy_helper as nh
from PIL import Image, ImageDraw

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import reference as ref  # noqa: E402  (pre-processing used only to tune biases)

OPSET = 17
IR = 8
F32 = np.float32

TAGS = ["chair", "coffee table", "sofa", "lamp", "floor", "wall", "living room", "cushion",
        "television", "bookshelf", "potted plant", "window", "door", "cabinet", "picture frame",
        "vase"]
THRESH_SEED = 7


# ----------------------------------------------------------------------------- graph helpers
class G:
    def __init__(self, name, seed):
        self.name = name
        self.rng = np.random.default_rng(seed)
        self.nodes, self.inits, self.inputs, self.outputs = [], [], [], []
        self.n = 0

    def init(self, arr, name=None):
        self.n += 1
        name = name or f"w{self.n}"
        self.inits.append(nh.from_array(np.asarray(arr), name))
        return name

    def const(self, arr):
        return self.init(np.asarray(arr))

    def rand(self, shape, scale):
        return self.init((self.rng.standard_normal(shape) * scale).astype(F32))

    def op(self, op_type, inputs, n_out=1, **attrs):
        self.n += 1
        outs = [f"t{self.n}_{i}" for i in range(n_out)]
        self.nodes.append(oh.make_node(op_type, inputs, outs, name=f"n{self.n}_{op_type}", **attrs))
        return outs[0] if n_out == 1 else outs

    def inp(self, name, dtype, shape):
        self.inputs.append(oh.make_tensor_value_info(name, dtype, shape))
        return name

    def out(self, src, name, dtype, shape):
        self.nodes.append(oh.make_node("Identity", [src], [name], name=f"out_{name}"))
        self.outputs.append(oh.make_tensor_value_info(name, dtype, shape))

    def model(self):
        g = oh.make_graph(self.nodes, self.name, self.inputs, self.outputs, self.inits)
        m = oh.make_model(g, opset_imports=[oh.make_opsetid("", OPSET)], producer_name="dovsg-make_tiny")
        m.ir_version = IR
        return m


def save(m, path):
    onnx.checker.check_model(m, full_check=True)
    onnx.save(m, path)


# ----------------------------------------------------------------------------- fixtures
def make_fixture(seed, w, h):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    c0 = rng.uniform(60, 200, 3); c1 = rng.uniform(60, 200, 3)
    t = (0.6 * yy / h + 0.4 * xx / w)[..., None]
    bg = c0 * (1 - t) + c1 * t
    im = Image.fromarray(np.clip(bg, 0, 255).astype(np.uint8))
    d = ImageDraw.Draw(im)
    # a "floor" band and some furniture-like shapes
    d.rectangle([0, int(h * 0.72), w, h], fill=tuple(int(v) for v in rng.uniform(40, 140, 3)))
    for _ in range(rng.integers(7, 11)):
        x0 = rng.uniform(0, w * 0.85); y0 = rng.uniform(0, h * 0.85)
        bw = rng.uniform(w * 0.08, w * 0.35); bh = rng.uniform(h * 0.08, h * 0.35)
        col = tuple(int(v) for v in rng.uniform(0, 255, 3))
        if rng.random() < 0.5:
            d.rectangle([x0, y0, x0 + bw, y0 + bh], fill=col)
        else:
            d.ellipse([x0, y0, x0 + bw, y0 + bh], fill=col)
    # blocky noise (4x4 cells): texture for the models, yet it keeps the PNGs small
    nz = np.repeat(np.repeat(rng.normal(0, 7, (h // 4 + 1, w // 4 + 1, 1)), 4, 0), 4, 1)[:h, :w]
    a = np.asarray(im).astype(np.float64) + nz
    return np.clip(np.round(a), 0, 255).astype(np.uint8)


FIXTURES = [("room_a.png", 11, 640, 480), ("room_b.png", 22, 640, 480), ("room_c_portrait.png", 33, 360, 640)]


def write_fixtures():
    os.makedirs(os.path.join(HERE, "fixtures"), exist_ok=True)
    imgs = []
    for name, seed, w, h in FIXTURES:
        a = make_fixture(seed, w, h)
        Image.fromarray(a).save(os.path.join(HERE, "fixtures", name), optimize=True)
        imgs.append(ref.load_rgb(os.path.join(HERE, "fixtures", name)))
    return imgs


# ----------------------------------------------------------------------------- tagger
def tagger(bias, seed=101, in_dtype=TP.FLOAT):
    g = G("tiny_tagger", seed)
    x = g.inp("image", in_dtype, ["N", 3, 384, 384])
    if in_dtype != TP.FLOAT:
        x = g.op("Cast", [x], to=TP.FLOAT)
    c = g.op("Conv", [x, g.rand([8, 3, 16, 16], 0.05), g.rand([8], 0.1)], strides=[16, 16])   # [N,8,24,24]
    c = g.op("Relu", [c])
    c = g.op("Conv", [c, g.rand([8, 8, 3, 3], 0.3)], strides=[2, 2], pads=[1, 1, 1, 1])        # [N,8,12,12]
    c = g.op("Tanh", [c])
    p = g.op("Flatten", [g.op("GlobalAveragePool", [c])], axis=1)                              # [N,8]
    m = g.op("GlobalMaxPool", [c])
    p = g.op("Concat", [p, g.op("Flatten", [m], axis=1)], axis=1)                                # [N,16]
    y = g.op("Add", [g.op("MatMul", [p, g.rand([16, 16], 1.0)]), g.init(bias.astype(F32))])
    g.out(y, "logits", TP.FLOAT, ["N", 16])
    return g.model()


# ----------------------------------------------------------------------------- detector
Q = 60
GRID_R, GRID_C = 6, 10


def detector(p, seed=202, ids_name="input_ids"):
    """img -> strided conv -> resize to a 6x10 grid: one query per cell (image and spatially
    dependent); text: hashed token embedding (Mod 97 + Gather) + sin(position_ids) + token type,
    times attention_mask, then a mean over text_self_attention_masks (per-phrase context);
    logits = query . token similarity + biases, padded to 256 columns with -inf."""
    g = G("tiny_detector", seed)
    img = g.inp("img", TP.FLOAT, [1, 3, "H", "W"])
    ids = g.inp(ids_name, TP.INT64, [1, "L"])
    am = g.inp("attention_mask", TP.BOOL, [1, "L"])
    pos = g.inp("position_ids", TP.INT64, [1, "L"])
    tt = g.inp("token_type_ids", TP.INT64, [1, "L"])
    tsam = g.inp("text_self_attention_masks", TP.BOOL, [1, "L", "L"])
    D = 16
    # image branch
    c = g.op("Conv", [img, g.rand([8, 3, 8, 8], 0.08), g.rand([8], 0.1)], strides=[8, 8])
    c = g.op("Relu", [c])
    c = g.op("AveragePool", [c], kernel_shape=[2, 2], strides=[2, 2])
    c = g.op("Resize", [c, "", "", g.const(np.array([1, 8, GRID_R, GRID_C], dtype=np.int64))], mode="linear")
    c = g.op("Reshape", [c, g.const(np.array([8, Q], dtype=np.int64))])
    c = g.op("Transpose", [c], perm=[1, 0])                                                     # [Q,8]
    mu = g.op("ReduceMean", [c], axes=[0], keepdims=1)
    c = g.op("Sub", [c, mu])
    c = g.op("Mul", [c, g.const(np.array(p["img_gain"], dtype=F32))])
    qh = g.op("Add", [g.op("MatMul", [c, g.rand([8, D], 1.0)]), g.rand([Q, D], 0.6)])
    qh = g.op("Tanh", [qh])                                                                   # [Q,D]
    # text branch
    hid = g.op("Mod", [ids, g.const(np.array(97, dtype=np.int64))])
    e = g.op("Gather", [g.rand([97, D], 1.0), hid], axis=0)                                   # [1,L,D]
    pf = g.op("Unsqueeze", [g.op("Cast", [pos], to=TP.FLOAT), g.const(np.array([2], dtype=np.int64))])
    pe = g.op("Sin", [g.op("Mul", [pf, g.init((g.rng.uniform(0.3, 1.5, D)).astype(F32))])])
    tf = g.op("Unsqueeze", [g.op("Cast", [tt], to=TP.FLOAT), g.const(np.array([2], dtype=np.int64))])
    te = g.op("Mul", [tf, g.rand([D], 1.0)])
    t = g.op("Add", [g.op("Add", [e, g.op("Mul", [pe, g.const(np.array(0.5, dtype=F32))])]), te])
    t = g.op("Mul", [t, g.const(np.array(p["tok_w"], dtype=F32))])
    amf = g.op("Unsqueeze", [g.op("Cast", [am], to=TP.FLOAT), g.const(np.array([2], dtype=np.int64))])
    t = g.op("Mul", [t, amf])
    mf = g.op("Cast", [tsam], to=TP.FLOAT)                                                    # [1,L,L]
    ctx = g.op("Div", [g.op("MatMul", [mf, t]), g.op("ReduceSum", [mf, g.const(np.array([-1], dtype=np.int64))], keepdims=1)])
    th = g.op("Tanh", [g.op("Add", [t, g.op("Mul", [ctx, g.const(np.array(p["ctx_w"], dtype=F32))])])])  # [1,L,D]
    # logits
    sim = g.op("MatMul", [qh, g.op("Transpose", [th], perm=[0, 2, 1])])                       # [1,Q,L]
    sim = g.op("Mul", [sim, g.const(np.array(p["sim_gain"], dtype=F32))])
    tb = g.op("Transpose", [g.op("MatMul", [th, g.rand([D, 1], p["tok_gain"])])], perm=[0, 2, 1])   # [1,1,L]
    qb = g.op("Add", [g.op("MatMul", [qh, g.rand([D, 1], p["q_gain"])]), g.init(p["q_bias"].astype(F32))])  # [Q,1]
    # peaky over tokens: the best token of a query gets the query score qb + offset, the others
    # fall off with their similarity gap (like a trained detector's per-query text scores)
    # special tokens ([CLS], [SEP], ".") get a low per-hash bias, as a trained model scores them low
    hb = np.zeros((97, 1), dtype=F32)
    hb[[101 % 97, 102 % 97, 1012 % 97]] = -p["special_pen"]
    tb = g.op("Add", [tb, g.op("Transpose", [g.op("Gather", [g.init(hb), hid], axis=0)], perm=[0, 2, 1])])
    sim = g.op("Add", [sim, tb])
    rel = g.op("Sub", [sim, g.op("ReduceMax", [sim], axes=[2], keepdims=1)])
    lg = g.op("Add", [g.op("Mul", [rel, g.const(np.array(p["sharp"], dtype=F32))]), qb])
    lg = g.op("Add", [lg, g.init(np.array(p["offset"], dtype=F32))])
    L = g.op("Slice", [g.op("Shape", [ids]), g.const(np.array([1], dtype=np.int64)), g.const(np.array([2], dtype=np.int64))])
    padn = g.op("Sub", [g.const(np.array([256], dtype=np.int64)), L])
    pads = g.op("Concat", [g.const(np.zeros(5, dtype=np.int64)), padn], axis=0)
    lg = g.op("Pad", [lg, pads, g.const(np.array(-np.inf, dtype=F32))], mode="constant")
    g.out(lg, "logits", TP.FLOAT, [1, Q, 256])
    # boxes: per-query base box + image-dependent offsets, through a sigmoid
    bl = g.op("Add", [g.op("MatMul", [qh, g.rand([D, 4], p["box_gain"])]), g.init(p["box_base"].astype(F32))])
    bx = g.op("Unsqueeze", [g.op("Sigmoid", [bl]), g.const(np.array([0], dtype=np.int64))])
    g.out(bx, "pred_boxes", TP.FLOAT, [1, Q, 4])
    return g.model()


def logit(p):
    p = np.asarray(p, dtype=np.float64)
    return np.log(p / (1 - p))


def detector_params(rng, offset=0.0):
    # base boxes: query q belongs to grid cell (r,c); centres jittered around the cell, some
    # queries copy a neighbour's base box (near duplicates for NMS)
    base = np.zeros((Q, 4))
    for q in range(Q):
        r, c = divmod(q, GRID_C)
        cx = (c + 0.5) / GRID_C + rng.normal(0, 0.03)
        cy = (r + 0.5) / GRID_R + rng.normal(0, 0.03)
        w = rng.uniform(0.08, 0.4); h = rng.uniform(0.08, 0.45)
        base[q] = [cx, cy, w, h]
    for q in rng.choice(Q, 12, replace=False):
        src = (q + rng.choice([-1, 1, -GRID_C, GRID_C])) % Q
        base[q] = base[src] + rng.normal(0, 0.015, 4)
    base[:, :2] = np.clip(base[:, :2], 0.05, 0.95)
    base[:, 2:] = np.clip(base[:, 2:], 0.06, 0.5)
    return {"img_gain": 3.0, "sim_gain": 0.6, "tok_gain": 0.3, "q_gain": 0.8, "tok_w": 0.35, "ctx_w": 2.5, "sharp": 8.0, "special_pen": 2.0,
            "q_bias": rng.normal(0, 0.8, (Q, 1)), "offset": offset,
            "box_gain": 0.15, "box_base": logit(base)}


# ----------------------------------------------------------------------------- SAM 2
def sam2_encoder(seed=303):
    g = G("tiny_sam2_encoder", seed)
    x = g.inp("image", TP.FLOAT, [1, 3, 1024, 1024])
    h0 = g.op("Tanh", [g.op("Conv", [x, g.rand([32, 3, 4, 4], 0.15), g.rand([32], 0.1)], strides=[4, 4])])
    h1 = g.op("AveragePool", [h0], kernel_shape=[2, 2], strides=[2, 2])
    h1 = g.op("Tanh", [g.op("Conv", [h1, g.rand([64, 32, 1, 1], 0.4), g.rand([64], 0.1)])])
    e = g.op("AveragePool", [h1], kernel_shape=[2, 2], strides=[2, 2])
    e = g.op("Tanh", [g.op("Conv", [e, g.rand([256, 4, 1, 1], 0.8), g.rand([256], 0.1)], group=16)])
    g.out(h0, "high_res_feats_0", TP.FLOAT, [1, 32, 256, 256])
    g.out(h1, "high_res_feats_1", TP.FLOAT, [1, 64, 128, 128])
    g.out(e, "image_embed", TP.FLOAT, [1, 256, 64, 64])
    return g.model()


def sam2_decoder(seed):
    """Mask logits of box b, mask k: (signed distance to the prompted box in 1024 px, box grown /
    shrunk per k) / 16 + a feature map from all three encoder outputs; plus terms that vanish for
    box labels [2,3] and has_mask_input 0. iou_predictions from box coordinates and mask means."""
    g = G("tiny_sam2_decoder", seed)
    emb = g.inp("image_embed", TP.FLOAT, [1, 256, 64, 64])
    h0 = g.inp("high_res_feats_0", TP.FLOAT, [1, 32, 256, 256])
    h1 = g.inp("high_res_feats_1", TP.FLOAT, [1, 64, 128, 128])
    pc = g.inp("point_coords", TP.FLOAT, ["B", 2, 2])
    pl = g.inp("point_labels", TP.FLOAT, ["B", 2])
    mi = g.inp("mask_input", TP.FLOAT, ["B", 1, 256, 256])
    hm = g.inp("has_mask_input", TP.FLOAT, ["B"])
    i64 = lambda v: g.const(np.array(v, dtype=np.int64))
    size256 = i64([1, 3, 256, 256])
    f0 = g.op("Conv", [h0, g.rand([3, 32, 1, 1], 0.06)])
    f1 = g.op("Resize", [g.op("Conv", [h1, g.rand([3, 64, 1, 1], 0.05)]), "", "", size256], mode="linear")
    f2 = g.op("Resize", [g.op("Conv", [emb, g.rand([3, 256, 1, 1], 0.03)]), "", "", size256], mode="linear")
    feat = g.op("Add", [g.op("Add", [f0, f1]), f2])                                   # [1,3,256,256]
    feat = g.op("Sub", [feat, g.op("ReduceMean", [feat], axes=[2, 3], keepdims=1)])
    feat = g.op("Mul", [feat, g.const(np.array([1.0, 1.6, 2.2], dtype=F32).reshape(1, 3, 1, 1))])
    # coordinate grids (pixel centres, 1024 space)
    grid = ((np.arange(256) + 0.5) * 4.0).astype(F32)
    u = g.const(grid.reshape(1, 1, 1, 256))
    v = g.const(grid.reshape(1, 1, 256, 1))
    flat = g.op("Reshape", [pc, i64([-1, 4])])                                           # [B,4] x0 y0 x1 y1
    col = lambda k: g.op("Reshape", [g.op("Slice", [flat, i64([k]), i64([k + 1]), i64([1])]), i64([-1, 1, 1, 1])])
    x0, y0, x1, y1 = col(0), col(1), col(2), col(3)
    d = g.op("Min", [g.op("Sub", [u, x0]), g.op("Sub", [x1, u]), g.op("Sub", [v, y0]), g.op("Sub", [y1, v])])  # [B,1,256,256]
    d = g.op("Add", [d, g.const(np.array([-14.0, 0.0, 14.0], dtype=F32).reshape(1, 3, 1, 1))])
    lg = g.op("Add", [g.op("Div", [d, g.const(np.array(16.0, dtype=F32))]), feat])
    lab = g.op("Sub", [g.op("ReduceSum", [pl, i64([1])], keepdims=1), g.const(np.array(5.0, dtype=F32))])  # [B,1]
    lab = g.op("Mul", [g.op("Reshape", [lab, i64([-1, 1, 1, 1])]), g.const(np.array(10.0, dtype=F32))])
    hmr = g.op("Reshape", [hm, i64([-1, 1, 1, 1])])
    mterm = g.op("Mul", [hmr, g.op("Add", [mi, g.const(np.array(5.0, dtype=F32))])])
    lg = g.op("Add", [g.op("Add", [lg, lab]), mterm])
    g.out(lg, "masks", TP.FLOAT, ["B", 3, 256, 256])
    mm = g.op("ReduceMean", [g.op("Sigmoid", [lg])], axes=[2, 3], keepdims=0)            # [B,3]
    bv = g.op("Div", [flat, g.const(np.array(1024.0, dtype=F32))])
    s = g.op("Add", [g.op("MatMul", [bv, g.rand([4, 3], 6.0)]), g.op("Mul", [mm, g.rand([3], 1.0)])])
    g.out(g.op("Sigmoid", [s]), "iou_predictions", TP.FLOAT, ["B", 3])
    return g.model()


# ----------------------------------------------------------------------------- CLIP
def clip_image(bias, seed=505, wrong_rank=False):
    g = G("tiny_clip_image", seed)
    if wrong_rank:
        x = g.inp("image", TP.FLOAT, ["N", 3, 224 * 224])
        x = g.op("Reshape", [x, g.const(np.array([-1, 3, 224, 224], dtype=np.int64))])
    else:
        x = g.inp("image", TP.FLOAT, ["N", 3, 224, 224])
    c = g.op("Relu", [g.op("Conv", [x, g.rand([8, 3, 8, 8], 0.08), g.rand([8], 0.1)], strides=[8, 8])])
    c = g.op("AveragePool", [c], kernel_shape=[2, 2], strides=[2, 2])                     # [N,8,14,14]
    c = g.op("Tanh", [g.op("Conv", [c, g.rand([16, 8, 1, 1], 0.6)])])
    a = g.op("Flatten", [g.op("GlobalAveragePool", [c])], axis=1)
    m = g.op("Flatten", [g.op("GlobalMaxPool", [c])], axis=1)
    f = g.op("Concat", [a, m], axis=1)                                                     # [N,32]
    y = g.op("Add", [g.op("MatMul", [f, g.rand([32, 32], 1.0)]), g.init(bias.astype(F32))])
    g.out(y, "embedding", TP.FLOAT, ["N", 32])
    return g.model()


# ----------------------------------------------------------------------------- tuning
def ort_session(m):
    import onnxruntime as ort
    return ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])


def tune_tagger(imgs, thr):
    """Per tag, put the threshold between two fixtures' logits (or below/above all) so that
    each fixture gets a different tag set with a margin."""
    rng = np.random.default_rng(55)
    s = ort_session(tagger(np.zeros(16, dtype=F32)))
    raw = np.concatenate([s.run(None, {"image": ref.tagger_input(im)})[0] for im in imgs]).astype(np.float64)  # [3,16]
    bias = np.zeros(16)
    forced = {"floor": 3, "living room": 2, "wall": 2, "cabinet": 1, "door": 1, "coffee table": 3, "chair": 2}
    for i, t in enumerate(TAGS):
        k = forced.get(t, rng.choice([0, 1, 1, 2, 2, 3]))
        r = np.sort(raw[:, i])[::-1]
        if k == 0:
            cut = r[0] + 0.8
        elif k == len(r):
            cut = r[-1] - 0.8
        else:
            cut = 0.5 * (r[k - 1] + r[k])
        bias[i] = logit(thr[i]) - cut
    return bias.astype(F32)


def fixture_runs(imgs, det_model, tok, tags_per_img):
    s = ort_session(det_model)
    outs = []
    for im, tags in zip(imgs, tags_per_img):
        classes = ref.class_list(tags, ref.REMOVE_SUBSTRINGS, ref.ADD_CLASSES)
        cap = ref.make_caption(classes)
        ids = np.array(tok.encode(cap).ids, dtype=np.int64)
        pos, m = ref.special_token_masks(ids)
        L = len(ids)
        feeds = {"img": ref.detector_image(im), "input_ids": ids[None], "attention_mask": np.ones((1, L), bool),
                 "position_ids": pos[None], "token_type_ids": np.zeros((1, L), np.int64),
                 "text_self_attention_masks": m[None]}
        outs.append((s.run(None, feeds), classes, ids))
    return outs


def main():
    imgs = write_fixtures()
    print("fixtures:", [(n, w, h) for n, _, w, h in FIXTURES])

    # tag list and thresholds (RAM++ style per-tag thresholds)
    thr = np.round(np.random.default_rng(THRESH_SEED).uniform(0.5, 0.8, len(TAGS)), 2)
    with open(os.path.join(HERE, "tag_list.txt"), "w") as f:
        f.write("\n".join(TAGS) + "\n")
    with open(os.path.join(HERE, "tag_thresholds.txt"), "w") as f:
        f.write("\n".join(f"{t:.2f}" for t in thr) + "\n")
    thr = thr.astype(F32)
    tb = tune_tagger(imgs, thr)
    tm = tagger(tb)
    save(tm, os.path.join(HERE, "tagger.onnx"))
    ts = ort_session(tm)
    tags_per_img = [ref.tagger_post(ts.run(None, {"image": ref.tagger_input(im)})[0], TAGS, thr)[0] for im in imgs]
    for t in tags_per_img:
        print("tags:", t)

    # detector: choose the seed/offset giving 10..25 candidates per fixture and every branch
    tok = ref.load_tokenizer()
    best = None
    for dseed in range(1000, 1200):
        rng = np.random.default_rng(dseed)
        p = detector_params(rng)
        dm = detector(p, seed=dseed)
        runs = fixture_runs(imgs, dm, tok, tags_per_img)
        # logits are linear in the offset: pick the offset giving ~16 candidates per fixture
        lmax = [r[0][0][0].max(axis=1).astype(np.float64) for r in runs]
        allv = np.sort(np.concatenate(lmax))[::-1]
        n_target = 16 * len(imgs)
        off = float(logit(0.2) - 0.5 * (allv[n_target - 1] + allv[n_target]))
        p["offset"] = off
        dm = detector(p, seed=dseed)
        runs = fixture_runs(imgs, dm, tok, tags_per_img)
        ok, info = check_detector(runs, tok, imgs)
        if ok:
            best = (dseed, p, dm, info)
            break
    if best is None:
        raise SystemExit("no detector seed satisfied the constraints")
    dseed, p, dm, info = best
    print(f"detector seed {dseed} offset {p['offset']:.3f}: {info}")
    save(dm, os.path.join(HERE, "detector.onnx"))

    save(sam2_encoder(), os.path.join(HERE, "sam2_encoder.onnx"))
    cm0 = clip_image(np.zeros(32, dtype=F32))
    save(cm0, os.path.join(HERE, "clip_image.onnx"))
    # decoder: a seed whose upsampled mask logits keep away from 0 (masks must match bit for bit)
    for sseed in range(404, 500):
        save(sam2_decoder(seed=sseed), os.path.join(HERE, "sam2_decoder.onnx"))
        sess = ref.sessions()
        runs = [ref.run_chain(im, sess, TAGS, thr, tok) for im in imgs]
        mmin = min(r["margins"]["upsampled_mask_logit_abs_min"] for r in runs)
        amin = min(d["mask_area"] for r in runs for d in r["detections"])
        kc = [sum(d["mask_index"] == k for r in runs for d in r["detections"]) for k in range(3)]
        if mmin > 1e-6 and amin >= 100 and min(kc) >= 3:
            break
    else:
        raise SystemExit("no decoder seed satisfied the constraints")
    print(f"decoder seed {sseed}: mask logit margin {mmin:.2e}, min mask area {amin}")

    # CLIP: centre the output on the fixture crops so that embeddings differ in direction
    cs = ort_session(cm0)
    pre = []
    for im, r in zip(imgs, runs):
        H, W = im.shape[:2]
        for d in r["detections"]:
            (x0, y0, x1, y1), _ = ref.clip_crop_box(d["box"], W, H)
            pre.append(cs.run(None, {"image": ref.clip_input(im[y0:y1, x0:x1])[None]})[0][0])
    cb = (-np.mean(pre, axis=0)).astype(F32)
    save(clip_image(cb), os.path.join(HERE, "clip_image.onnx"))

    write_bad(tb, p, dseed)
    check_all()


def check_detector(runs, tok, imgs):
    n_cand, n_final, n_nms, n_unmatched, unmatched_final = [], [], [], 0, 0
    min_margin = 1.0
    for (outs, classes, ids), im in zip(runs, imgs):
        logits, boxes = outs
        H, W = im.shape[:2]
        s = ref.sigmoid32(logits[0]).astype(np.float64)
        min_margin = min(min_margin, np.min(np.abs(s.max(1) - 0.2)))
        c = ref.detector_post(logits, boxes, ids, tok, classes, W, H)
        if not c:
            return False, "no candidates"
        sk = s[[x["query"] for x in c], :len(ids)]
        min_margin = min(min_margin, np.min(np.abs(sk - 0.2)))
        keep, removed = ref.nms([x["box"] for x in c], [x["score"] for x in c], 0.5)
        iou = ref.iou_all([x["box"] for x in c]); np.fill_diagonal(iou, 0)
        if np.min(np.abs(iou - 0.5)) < 2e-3:
            return False, "iou margin"
        sizes = np.array([[x["box"][2] - x["box"][0], x["box"][3] - x["box"][1]] for x in c])
        if sizes.min() < 5:
            return False, "tiny box"
        final = [c[i] for i in keep if c[i]["class"] is not None]
        n_cand.append(len(c)); n_final.append(len(final)); n_nms.append(len(removed))
        n_unmatched += sum(x["class"] is None for x in c)
        unmatched_final += sum(c[i]["class"] is None for i in keep)
        for f in final:
            bx = f["box"]
            if not (bx[0] < W - 25 and bx[2] > 25 and bx[1] < H - 25 and bx[3] > 25):
                return False, "box outside"
    info = dict(cand=n_cand, final=n_final, nms=n_nms, unmatched=n_unmatched, unmatched_after_nms=unmatched_final,
                margin=float(min_margin))
    ok = (all(8 <= n <= 25 for n in n_cand) and n_unmatched <= 0.3 * sum(n_cand) and max(n_final) >= 5 and min(n_final) >= 2 and sum(n_nms) >= 2
          and unmatched_final >= 1 and min_margin > 2e-4)
    return ok, info


def write_bad(tagger_bias, det_params, dseed):
    bad = os.path.join(HERE, "bad")
    os.makedirs(bad, exist_ok=True)
    save(detector(det_params, seed=dseed, ids_name="token_ids"), os.path.join(bad, "detector_renamed_input_ids.onnx"))
    save(tagger(tagger_bias, in_dtype=TP.DOUBLE), os.path.join(bad, "tagger_float64_input.onnx"))
    save(clip_image(np.zeros(32, dtype=F32), wrong_rank=True), os.path.join(bad, "clip_image_rank3_input.onnx"))
    with open(os.path.join(bad, "not_onnx.onnx"), "wb") as f:
        f.write(np.random.default_rng(99).integers(0, 256, 1024, dtype=np.uint8).tobytes())


def check_all():
    import onnxruntime as ort
    for n in ["tagger", "detector", "sam2_encoder", "sam2_decoder", "clip_image"]:
        path = os.path.join(HERE, n + ".onnx")
        m = onnx.load(path)
        onnx.checker.check_model(m, full_check=True)
        s = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
        io = [(i.name, i.type, i.shape) for i in s.get_inputs()], [(o.name, o.type, o.shape) for o in s.get_outputs()]
        print(f"ok {n}.onnx ({os.path.getsize(path)} B): in={io[0]} out={io[1]}")
    for n in sorted(os.listdir(os.path.join(HERE, "bad"))):
        path = os.path.join(HERE, "bad", n)
        try:
            s = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
            print(f"bad/{n} loads: in={[(i.name, i.type, i.shape) for i in s.get_inputs()]}")
        except Exception as e:  # noqa: BLE001
            print(f"bad/{n} does not load: {str(e)[:80]}")


if __name__ == "__main__":
    main()
