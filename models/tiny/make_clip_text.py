#!/usr/bin/env python3
"""Builds the CLIP text-tower fixtures: a tiny random-weight stand-in of the open_clip ViT-H-14
text tower, CLIP's BPE tokenizer as a `tokenizer.json`, and reference token ids + embeddings.

Run:  /tmp/i12/venv/bin/python models/tiny/make_clip_text.py
Needs numpy, onnx, onnxruntime, tokenizers, and open_clip_torch (`pip install ftfy regex
wcwidth` and `pip install open_clip_torch --no-deps`: torch itself is not needed, see
`open_clip_tokenize`).

Writes, in models/tiny/:
- clip_tokenizer.json: the real CLIP vocabulary (49408 tokens) and merges, converted from
  open_clip's `bpe_simple_vocab_16e6.txt.gz` the way `transformers`' CLIPConverter does (NFC +
  whitespace + lower-case normalizer, CLIP's pre-tokenizer regex, byte-level alphabet, BPE with
  `</w>` word ends), but with no post-processor, no padding and no truncation: the Rust side adds
  `<start_of_text>`/`<end_of_text>`, truncates and pads as `open_clip.tokenize` does.
- clip_text.onnx: input `text` int64 [N, 77], output `embedding` float32 [N, 32]. Seeded random
  weights; a token's term is a table row (id mod 97) plus a positional row, summed causally over
  positions (CumSum, standing in for the causal mask), and the row at `argmax(text)` (the
  end-of-text token, as CLIP pools) is projected. Opset 17, IR version 8.
- clip_text_reference.json: for each phrase, open_clip's token ids (its own SimpleTokenizer
  code) and the L2-normalised embedding from onnxruntime.
"""
import gzip
import importlib.util
import json
import os
import re
import sys
import types

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto as TP, helper as oh, numpy_helper as nh
from tokenizers import Regex, Tokenizer, decoders, normalizers, pre_tokenizers
from tokenizers.models import BPE

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
OPSET = 17
IR = 8
CONTEXT = 77
DIM = 32
TABLE = 97
SEED = 1212


def load_open_clip_tokenizer():
    """open_clip's `tokenizer.py`, imported on its own with a two-function numpy stand-in for
    torch (it only calls `torch.zeros` and `torch.tensor` to build the [N, 77] result)."""
    spec = importlib.util.find_spec("open_clip")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("open_clip is not installed: pip install open_clip_torch --no-deps")
    folder = list(spec.submodule_search_locations)[0]
    if "torch" not in sys.modules:
        torch = types.ModuleType("torch")
        torch.long = np.int64
        torch.Tensor = np.ndarray
        torch.LongTensor = np.ndarray
        torch.zeros = lambda *shape, dtype=None: np.zeros(shape, dtype=dtype)
        torch.tensor = lambda data, dtype=None: np.asarray(data, dtype=dtype)
        sys.modules["torch"] = torch
    mod_spec = importlib.util.spec_from_file_location(
        "open_clip_tokenizer", os.path.join(folder, "tokenizer.py"))
    mod = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(mod)
    return mod


def open_clip_version():
    spec = importlib.util.find_spec("open_clip")
    folder = list(spec.submodule_search_locations)[0]
    with open(os.path.join(folder, "version.py"), encoding="utf-8") as f:
        return re.search(r"__version__ = '([^']+)'", f.read()).group(1)


def clip_tokenizer_json(oc):
    """CLIP's BPE as a tokenizers `Tokenizer` (transformers' CLIPConverter layout, with the
    byte-level step told not to split again: CLIP's own regex already did)."""
    st = oc.SimpleTokenizer()
    merges = list(st.bpe_ranks.keys())
    vocab = dict(st.encoder)
    tok = Tokenizer(BPE(vocab=vocab, merges=merges, dropout=None, continuing_subword_prefix="",
                        end_of_word_suffix="</w>", fuse_unk=False, unk_token="<end_of_text>"))
    tok.normalizer = normalizers.Sequence(
        [normalizers.NFC(), normalizers.Replace(Regex(r"\s+"), " "), normalizers.Lowercase()])
    tok.pre_tokenizer = pre_tokenizers.Sequence([
        pre_tokenizers.Split(
            Regex(r"""'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+"""),
            behavior="removed", invert=True),
        pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False),
    ])
    tok.decoder = decoders.ByteLevel()
    tok.add_special_tokens(["<start_of_text>", "<end_of_text>"])
    return tok, st


def text_tower():
    rng = np.random.default_rng(SEED)
    inits = [
        nh.from_array(np.array(TABLE, dtype=np.int64), "table_size"),
        nh.from_array((rng.standard_normal((TABLE, DIM)) * 0.5).astype(np.float32), "token_table"),
        nh.from_array((rng.standard_normal((CONTEXT, DIM)) * 0.2).astype(np.float32), "positions"),
        nh.from_array(np.array(1, dtype=np.int64), "axis_seq"),
        nh.from_array((rng.standard_normal((DIM, DIM)) / np.sqrt(DIM)).astype(np.float32), "proj"),
    ]
    nodes = [
        oh.make_node("Mod", ["text", "table_size"], ["row"]),
        oh.make_node("Gather", ["token_table", "row"], ["tok"], axis=0),
        oh.make_node("Add", ["tok", "positions"], ["x"]),
        oh.make_node("CumSum", ["x", "axis_seq"], ["causal"]),
        oh.make_node("Tanh", ["causal"], ["h"]),
        oh.make_node("ArgMax", ["text"], ["eot"], axis=1, keepdims=1),
        oh.make_node("GatherND", ["h", "eot"], ["pooled"], batch_dims=1),
        oh.make_node("MatMul", ["pooled", "proj"], ["embedding"]),
    ]
    g = oh.make_graph(
        nodes, "tiny_clip_text",
        [oh.make_tensor_value_info("text", TP.INT64, ["N", CONTEXT])],
        [oh.make_tensor_value_info("embedding", TP.FLOAT, ["N", DIM])],
        inits)
    m = oh.make_model(g, opset_imports=[oh.make_opsetid("", OPSET)],
                      producer_name="dovsg-make_clip_text")
    m.ir_version = IR
    onnx.checker.check_model(m, full_check=True)
    return m


def add_classes():
    """DOVSG_ADD_CLASSES of src/config/perception.rs, in order."""
    with open(os.path.join(ROOT, "src/config/perception.rs"), encoding="utf-8") as f:
        src = f.read()
    body = re.search(r"pub const DOVSG_ADD_CLASSES: \[&str; \d+\] = \[(.*?)\];", src, re.S)
    return re.findall(r'"((?:[^"\\]|\\.)*)"', body.group(1))


def phrases():
    long = ("a photograph of a very long and winding description of a kitchen counter with "
            "a blue bottle, a green container, an apple, a potato, an orange, an eggplant, "
            "a yellow bottle, some corn, a chili pepper, small scissors, the keys, a pen, a "
            "plate on a long table next to a big table and a cabinet with a handle, plus a "
            "blue and grey umbrella leaning on the wall by the door")
    return add_classes() + [
        long,
        "",
        "The RED Mug, on Bob's table!! (2 cups; 3.5 kg)",
        "  tabs\tand   newlines\n",
        "Café CRÈME brûlée",
    ]


def main():
    oc = load_open_clip_tokenizer()
    tok, st = clip_tokenizer_json(oc)
    tok_path = os.path.join(HERE, "clip_tokenizer.json")
    tok.save(tok_path, pretty=False)

    m = text_tower()
    onnx_path = os.path.join(HERE, "clip_text.onnx")
    onnx.save(m, onnx_path)

    texts = phrases()
    ids = oc.tokenize(texts, context_length=CONTEXT)
    assert ids.shape == (len(texts), CONTEXT) and ids.dtype == np.int64
    # The file must give open_clip's ids before bos/eos/truncation (checked here, and in Rust).
    check = Tokenizer.from_file(tok_path)
    for t, row in zip(texts, ids):
        body = check.encode(t, add_special_tokens=False).ids
        want = [st.sot_token_id] + body + [st.eot_token_id]
        if len(want) > CONTEXT:
            want = want[:CONTEXT]
            want[-1] = st.eot_token_id
        want += [0] * (CONTEXT - len(want))
        assert list(row) == want, (t, list(row), want)

    sess = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    (emb,) = sess.run(["embedding"], {"text": ids})
    emb = emb / np.linalg.norm(emb, axis=1, keepdims=True)
    assert np.isfinite(emb).all()
    ref = {
        "producer": f"open_clip_torch {open_clip_version()} SimpleTokenizer (its tokenizer.py, "
                    f"torch replaced by numpy) + onnxruntime {ort.__version__}",
        "context_length": CONTEXT,
        "sot_token_id": st.sot_token_id,
        "eot_token_id": st.eot_token_id,
        "phrases": texts,
        "token_ids": [[int(v) for v in row] for row in ids],
        "embeddings": [[float(v) for v in row] for row in emb],
    }
    with open(os.path.join(HERE, "clip_text_reference.json"), "w", encoding="utf-8") as f:
        json.dump(ref, f, indent=1)
        f.write("\n")
    print(f"{tok_path}: {os.path.getsize(tok_path)} bytes, vocab {check.get_vocab_size()}")
    print(f"{onnx_path}: {os.path.getsize(onnx_path)} bytes; {len(texts)} reference phrases")


if __name__ == "__main__":
    main()
