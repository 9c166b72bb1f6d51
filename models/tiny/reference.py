#!/usr/bin/env python3
"""Reference outputs of the tiny ONNX perception chain (issue 12 contract, /tmp/i12/SPEC.md).

Run:  /tmp/i12/venv/bin/python models/tiny/reference.py
Needs numpy, Pillow, onnxruntime, tokenizers and models/all-minilm-l6-v2/tokenizer.json.
Writes models/tiny/reference.json.

Every pre/post-processing step is written here with numpy + Pillow only, following the upstream
Python code named in the comments (RAM, GroundingDINO, SAM 2, open_clip, DovSG / ConceptGraphs).
Float arithmetic is done in float32 where upstream does it in float32 torch tensors.
"""
import hashlib
import json
import os
import sys

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
TOKENIZER = os.path.join(ROOT, "models", "all-minilm-l6-v2", "tokenizer.json")

F32 = np.float32
IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=F32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=F32)
CLIP_MEAN = np.array([0.48145466, 0.4578275, 0.40821073], dtype=F32)   # open_clip OPENAI_DATASET_MEAN
CLIP_STD = np.array([0.26862954, 0.26130258, 0.27577711], dtype=F32)   # open_clip OPENAI_DATASET_STD

BOX_THRESHOLD = 0.2
TEXT_THRESHOLD = 0.2
NMS_THRESHOLD = 0.5
CLIP_PADDING = 20
MASKED_WEIGHT = 0.75

# DovSG dovsg/memory/ram_groundingdino_sam2_clip_semantic_memory.py,
# RamGroundingDinoSAM2ClipDataset.__init__: self.remove_classes / self.add_classes (verbatim,
# including the duplicate "green container" and the capitalised entries; the bg_classes
# ["wall", "floor", "ceiling"] are commented out there, so they are not added).
REMOVE_SUBSTRINGS = [
    "room", "kitchen", "office", "house", "home", "building", "corner",
    "shadow", "carpet", "photo", "shade", "stall", "space", "aquarium",
    "apartment", "image", "city", "blue", "skylight", "hallway",
    "bureau", "modern", "salon", "doorway", "wall lamp", "wood floor",
    "floor", "ladder", "sink", "counter top", "door", "screen door", "hardwood",
    "shower curtain", "curtain", "slide", "peak", "closet",
    "man", "woman", "child", "boy", "girl", "person", "human", "drawer",
    "food", "vegetable", "fruit",
]
ADD_CLASSES = [
    "handle", "Bottled Coke", "Canned Beer", "apple", "potato", "green toy", "blue bottle",
    "green container", "blue and grey umbrella", "blue toy", "pen", "orange", "eggplant",
    "yellow bottle", "corn", "chili pepper", "small scissors", "keys", "green container",
    "cabinet", "long table", "big table", "plate",
]


# ----------------------------------------------------------------------------- helpers
def stats(a):
    a = np.asarray(a)
    flat = a.reshape(-1)
    if a.dtype == np.bool_:
        first = [int(v) for v in flat[:8]]
        s = float(flat.astype(np.float64).sum())
        sa = s
    elif np.issubdtype(a.dtype, np.integer):
        first = [int(v) for v in flat[:8]]
        s = float(flat.astype(np.float64).sum())
        sa = float(np.abs(flat.astype(np.float64)).sum())
    else:
        f64 = flat.astype(np.float64)
        fin = np.isfinite(f64)
        first = [float(v) if np.isfinite(v) else ("-inf" if v < 0 else "inf") for v in flat[:8]]
        # -inf entries (detector logits columns >= L) are left out of the sums; count them.
        s = float(f64[fin].sum())
        sa = float(np.abs(f64[fin]).sum())
        out = {"shape": list(a.shape), "dtype": str(a.dtype), "sum": s, "sum_abs": sa, "first": first}
        if not fin.all():
            out["non_finite"] = int((~fin).sum())
        return out
    return {"shape": list(a.shape), "dtype": str(a.dtype), "sum": s, "sum_abs": sa, "first": first}


def sigmoid32(x):
    x = np.asarray(x, dtype=F32)
    with np.errstate(over="ignore"):   # exp(+inf) for the -inf logit columns -> probability 0
        return (F32(1.0) / (F32(1.0) + np.exp(-x))).astype(F32)


def to_float_normalised(u8_hwc, mean, std):
    """torchvision ToTensor (u8 -> float32 / 255) + Normalize ((x - mean) / std, float32), HWC -> CHW."""
    x = u8_hwc.astype(F32) / F32(255.0)
    x = (x - mean) / std
    return np.ascontiguousarray(x.transpose(2, 0, 1)).astype(F32)


def load_rgb(path):
    im = Image.open(path)
    assert im.mode == "RGB", im.mode
    return np.asarray(im, dtype=np.uint8).copy()


# ----------------------------------------------------------------------------- 1. tagger
def tagger_input(img):
    """RAM inference transform (ram.transform.get_transform): Resize((384,384)) on the PIL image
    (torchvision -> PIL resize BILINEAR), ToTensor, Normalize(ImageNet)."""
    pil = Image.fromarray(img).resize((384, 384), Image.BILINEAR)
    return to_float_normalised(np.asarray(pil), IMAGENET_MEAN, IMAGENET_STD)[None]


def tagger_post(logits, tag_list, thresholds):
    """RAM.generate_tag: targets = sigmoid(logits) > class_threshold; tags in tag-list order."""
    p = sigmoid32(logits[0])
    keep = p > thresholds.astype(F32)
    return [t for t, k in zip(tag_list, keep) if k], p


def class_list(tags, remove_substrings, add_classes):
    """DovSG RamGroundingDinoSAM2ClipDataset.process_tag_classes: text_prompt = ' | '.join(tags)
    with ' | ' -> '.', split on '.', strip, drop empty; drop every class containing a removed
    substring (c in obj_class.lower()); then append every add_class not already present."""
    classes = ".".join(tags).split(".")
    classes = [c.strip() for c in classes]
    classes = [c for c in classes if c != ""]
    for r in remove_substrings:
        classes = [c for c in classes if r not in c.lower()]
    for a in add_classes:
        if a not in classes:
            classes.append(a)
    return classes


# ----------------------------------------------------------------------------- 2. detector
def gdino_size(w, h, size=800, max_size=1333):
    """groundingdino.datasets.transforms.resize.get_size_with_aspect_ratio; returns (ow, oh)."""
    if max_size is not None:
        mn = float(min((w, h)))
        mx = float(max((w, h)))
        if mx / mn * size > max_size:
            size = int(round(max_size * mn / mx))
    if (w <= h and w == size) or (h <= w and h == size):
        return w, h
    if w < h:
        ow = size
        oh = int(size * h / w)
    else:
        oh = size
        ow = int(size * w / h)
    return ow, oh


def detector_image(img):
    """groundingdino.util.inference.load_image / Model.preprocess_image: RandomResize([800],
    max_size=1333) (torchvision F.resize on PIL -> BILINEAR), ToTensor, Normalize(ImageNet)."""
    h, w = img.shape[:2]
    ow, oh = gdino_size(w, h)
    pil = Image.fromarray(img).resize((ow, oh), Image.BILINEAR)
    return to_float_normalised(np.asarray(pil), IMAGENET_MEAN, IMAGENET_STD)[None]


def make_caption(classes):
    """Contract: ' . '.join(classes) + ' .' then groundingdino preprocess_caption (lower, strip,
    add ' .' unless it ends with '.'). Upstream Model.predict_with_classes uses '. '.join(classes);
    the BERT pre-tokenizer splits '.' off, so both spellings give the same token ids."""
    caption = " . ".join(classes) + " ."
    caption = caption.lower().strip()
    if not caption.endswith("."):
        caption = caption + " ."
    return caption


def load_tokenizer():
    from tokenizers import Tokenizer
    tok = Tokenizer.from_file(TOKENIZER)
    tok.no_padding()                       # GroundingDINO: padding="longest" of a batch of one
    tok.enable_truncation(max_length=256)  # max_text_len 256
    return tok


def special_token_masks(input_ids, special=(101, 102, 1012, 1029)):
    """groundingdino.models.GroundingDINO.bertwarper.generate_masks_with_special_tokens_and_transfer_map
    (batch of one): identity attention, block-diagonal between special tokens; position ids restart
    at 0 after every special token."""
    L = len(input_ids)
    ids = np.asarray(input_ids)
    mask = np.eye(L, dtype=bool)
    pos = np.zeros(L, dtype=np.int64)
    cols = [i for i in range(L) if ids[i] in special]
    prev = 0
    for col in cols:
        if col == 0 or col == L - 1:
            mask[col, col] = True
            pos[col] = 0
        else:
            mask[prev + 1:col + 1, prev + 1:col + 1] = True
            pos[prev + 1:col + 1] = np.arange(0, col - prev)
        prev = col
    return pos, mask


def detector_post(logits, boxes, input_ids, tok, classes, W, H):
    """groundingdino.util.inference.predict + Model.post_process_result + Model.phrases2classes."""
    s = sigmoid32(logits[0])                     # [Q,256]
    smax = s.max(axis=1)
    keep = np.nonzero(smax > F32(BOX_THRESHOLD))[0]
    out = []
    for q in keep:
        posmap = s[q] > F32(TEXT_THRESHOLD)      # get_phrases_from_posmap(left_idx=0, right_idx=255)
        posmap[0:1] = False
        posmap[255:] = False
        idx = np.nonzero(posmap)[0].tolist()
        ids = [int(input_ids[i]) for i in idx]
        phrase = tok.decode(ids, skip_special_tokens=False).replace(".", "")
        cls = None
        for c in classes:                         # phrases2classes: first class that is a substring
            if c in phrase:
                cls = c
                break
        cx, cy, w, h = (boxes[0, q] * np.array([W, H, W, H], dtype=F32)).astype(F32)
        # torchvision box_convert cxcywh -> xyxy
        xyxy = np.array([cx - F32(0.5) * w, cy - F32(0.5) * h, cx + F32(0.5) * w, cy + F32(0.5) * h], dtype=F32)
        out.append({"query": int(q), "box": xyxy, "score": F32(smax[q]), "phrase": phrase,
                    "class": cls, "token_positions": idx})
    return out


def nms(boxes, scores, thr):
    """torchvision.ops.nms (CPU kernel): order by score descending, suppress IoU > thr, float32."""
    if len(boxes) == 0:
        return [], []
    b = np.asarray(boxes, dtype=F32)
    order = np.argsort(-np.asarray(scores, dtype=F32), kind="stable")
    x1, y1, x2, y2 = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    areas = (x2 - x1) * (y2 - y1)
    supp = np.zeros(len(b), dtype=bool)
    keep, removed = [], []
    for ii, i in enumerate(order):
        if supp[i]:
            continue
        keep.append(int(i))
        for j in order[ii + 1:]:
            if supp[j]:
                continue
            xx1 = max(x1[i], x1[j]); yy1 = max(y1[i], y1[j])
            xx2 = min(x2[i], x2[j]); yy2 = min(y2[i], y2[j])
            w = max(F32(0), F32(xx2 - xx1)); h = max(F32(0), F32(yy2 - yy1))
            inter = F32(w * h)
            ovr = F32(inter / F32(areas[i] + areas[j] - inter))
            if ovr > F32(thr):
                supp[j] = True
                removed.append((int(j), int(i), float(ovr)))
    return keep, removed


def iou_all(boxes):
    b = np.asarray(boxes, dtype=np.float64)
    n = len(b)
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            xx1 = max(b[i, 0], b[j, 0]); yy1 = max(b[i, 1], b[j, 1])
            xx2 = min(b[i, 2], b[j, 2]); yy2 = min(b[i, 3], b[j, 3])
            inter = max(0, xx2 - xx1) * max(0, yy2 - yy1)
            ai = (b[i, 2] - b[i, 0]) * (b[i, 3] - b[i, 1]); aj = (b[j, 2] - b[j, 0]) * (b[j, 3] - b[j, 1])
            out[i, j] = inter / (ai + aj - inter)
    return out


# ----------------------------------------------------------------------------- 3. SAM 2
def pil_f_resize(chw, size_wh):
    """torchvision Resize(antialias=True) on a float tensor == PIL's resampling algorithm computed
    in float: Pillow mode 'F' per channel (horizontal pass, then vertical)."""
    out = []
    for c in range(chw.shape[0]):
        im = Image.fromarray(np.ascontiguousarray(chw[c], dtype=F32))
        assert im.mode == "F"
        out.append(np.asarray(im.resize(size_wh, Image.BILINEAR), dtype=F32))
    return np.stack(out)


def sam2_image(img):
    """sam2.utils.transforms.SAM2Transforms.__call__: ToTensor (/255), Resize((1024,1024))
    (tensor, antialias), Normalize(ImageNet)."""
    x = img.astype(F32) / F32(255.0)
    x = pil_f_resize(x.transpose(2, 0, 1), (1024, 1024))
    x = (x - IMAGENET_MEAN[:, None, None]) / IMAGENET_STD[:, None, None]
    return x[None].astype(F32)


def sam2_prompts(boxes, W, H):
    """SAM2ImagePredictor.predict(box=...): transform_boxes -> transform_coords(normalize=True):
    x / w * 1024, y / h * 1024 (float32; equal to x*1024/W since 1024 is a power of two);
    box labels [2, 3]; mask_input zeros; has_mask_input 0."""
    b = np.asarray(boxes, dtype=F32).reshape(-1, 2, 2)
    sc = np.array([W, H], dtype=F32)
    pc = (b / sc * F32(1024.0)).astype(F32)
    B = len(b)
    labels = np.tile(np.array([[2, 3]], dtype=F32), (B, 1))
    mask_input = np.zeros((B, 1, 256, 256), dtype=F32)
    has_mask = np.zeros((B,), dtype=F32)
    return pc, labels, mask_input, has_mask


def interp_bilinear(x, out_h, out_w):
    """torch.nn.functional.interpolate(mode='bilinear', align_corners=False), float32, one 2-D map:
    src = (dst + 0.5) * (in / out) - 0.5 clamped at 0; i1 = min(i0 + 1, in - 1);
    out = h0l * (w0l * a + w1l * b) + h1l * (w0l * c + w1l * d)."""
    in_h, in_w = x.shape

    def idx(n_in, n_out):
        scale = F32(n_in) / F32(n_out)
        src = (np.arange(n_out, dtype=F32) + F32(0.5)) * scale - F32(0.5)
        src = np.maximum(src, F32(0)).astype(F32)
        i0 = src.astype(np.int64)
        i1 = np.minimum(i0 + 1, n_in - 1)
        l1 = (src - i0.astype(F32)).astype(F32)
        l0 = (F32(1) - l1).astype(F32)
        return i0, i1, l0, l1

    h0, h1, hl0, hl1 = idx(in_h, out_h)
    w0, w1, wl0, wl1 = idx(in_w, out_w)
    x = x.astype(F32)
    top = wl0[None, :] * x[h0][:, w0] + wl1[None, :] * x[h0][:, w1]
    bot = wl0[None, :] * x[h1][:, w0] + wl1[None, :] * x[h1][:, w1]
    return (hl0[:, None] * top + hl1[:, None] * bot).astype(F32)


# ----------------------------------------------------------------------------- 4. CLIP
def clip_crop_box(box, W, H, padding=CLIP_PADDING):
    """ConceptGraphs compute_clip_features / DovSG: padding clamped to the image, then the crop box
    rounded with Python round() (PIL Image.crop rounds; DovSG itself truncates with int())."""
    x_min, y_min, x_max, y_max = [F32(v) for v in box]
    x0 = max(x_min - F32(padding), F32(0))
    y0 = max(y_min - F32(padding), F32(0))
    x1 = min(x_max + F32(padding), F32(W))
    y1 = min(y_max + F32(padding), F32(H))
    raw = [float(x0), float(y0), float(x1), float(y1)]
    return [int(round(v)) for v in raw], raw


def clip_input(crop_u8):
    """open_clip image_transform(is_train=False): Resize(224, BICUBIC) on the shorter side
    (torchvision _compute_resized_output_size), CenterCrop(224), ToTensor, Normalize(OPENAI)."""
    h, w = crop_u8.shape[:2]
    if w <= h:
        nw, nh = 224, int(224 * h / w)
    else:
        nh, nw = 224, int(224 * w / h)
    pil = Image.fromarray(crop_u8).resize((nw, nh), Image.BICUBIC)
    a = np.asarray(pil)
    top = int(round((nh - 224) / 2.0))
    left = int(round((nw - 224) / 2.0))
    a = a[top:top + 224, left:left + 224]
    return to_float_normalised(a, CLIP_MEAN, CLIP_STD)


def l2n(x):
    x = np.asarray(x, dtype=F32)
    return (x / np.linalg.norm(x, axis=-1, keepdims=True).astype(F32)).astype(F32)


# ----------------------------------------------------------------------------- the chain
def read_lists(d=HERE):
    tags = [l.rstrip("\n") for l in open(os.path.join(d, "tag_list.txt")) if l.strip()]
    thr = np.array([float(l) for l in open(os.path.join(d, "tag_thresholds.txt")) if l.strip()], dtype=F32)
    assert len(tags) == len(thr)
    return tags, thr


def sessions(d=HERE):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    mk = lambda n: ort.InferenceSession(os.path.join(d, n + ".onnx"), so, providers=["CPUExecutionProvider"])
    return {n: mk(n) for n in ["tagger", "detector", "sam2_encoder", "sam2_decoder", "clip_image"]}


def run_chain(img, sess, tag_list, thresholds, tok, remove=REMOVE_SUBSTRINGS, add=ADD_CLASSES, full=True):
    H, W = img.shape[:2]
    stages, raw, margins = {}, {}, {}
    # 1. tags
    x = tagger_input(img)
    stages["tagger.image"] = stats(x)
    (tl,) = sess["tagger"].run(["logits"], {"image": x})
    raw["tagger.logits"] = stats(tl)
    tags, p = tagger_post(tl, tag_list, thresholds)
    margins["tag_prob_vs_threshold"] = float(np.min(np.abs(p.astype(np.float64) - thresholds.astype(np.float64))))
    classes = class_list(tags, remove, add)
    # 2. detector
    caption = make_caption(classes)
    enc = tok.encode(caption)
    input_ids = np.array(enc.ids, dtype=np.int64)
    L = len(input_ids)
    pos, tsam = special_token_masks(input_ids)
    feeds = {
        "img": detector_image(img),
        "input_ids": input_ids[None],
        "attention_mask": np.ones((1, L), dtype=bool),
        "position_ids": pos[None],
        "token_type_ids": np.zeros((1, L), dtype=np.int64),
        "text_self_attention_masks": tsam[None],
    }
    for k, v in feeds.items():
        stages["detector." + k] = stats(v)
    logits, boxes = sess["detector"].run(["logits", "pred_boxes"], feeds)
    raw["detector.logits"] = stats(logits)
    raw["detector.pred_boxes"] = stats(boxes)
    s = sigmoid32(logits[0]).astype(np.float64)
    margins["query_score_vs_box_threshold"] = float(np.min(np.abs(s.max(axis=1) - BOX_THRESHOLD)))
    cands = detector_post(logits, boxes, input_ids, tok, classes, W, H)
    if cands:
        sk = s[[c["query"] for c in cands], :L]
        margins["token_score_vs_text_threshold"] = float(np.min(np.abs(sk - TEXT_THRESHOLD)))
    keep, removed = nms([c["box"] for c in cands], [c["score"] for c in cands], NMS_THRESHOLD)
    if len(cands) > 1:
        iou = iou_all([c["box"] for c in cands])
        np.fill_diagonal(iou, 0)
        margins["iou_vs_nms_threshold"] = float(np.min(np.abs(iou - NMS_THRESHOLD)))
    after_nms = [cands[i] for i in keep]
    dets = [c for c in after_nms if c["class"] is not None]
    result = {"tags": tags, "classes": classes, "caption": caption,
              "input_ids": input_ids.tolist(), "position_ids": pos.tolist(),
              "candidates": [{"query": c["query"], "box": [float(v) for v in c["box"]], "score": float(c["score"]),
                              "phrase": c["phrase"], "class": c["class"], "token_positions": c["token_positions"],
                              "kept_by_nms": i in keep} for i, c in enumerate(cands)],
              "nms_removed": [{"removed": cands[j]["query"], "by": cands[i]["query"], "iou": o} for j, i, o in removed]}
    if not full:
        result.update(stages=stages, raw=raw, margins=margins, detections=dets)
        return result
    # 3. SAM 2
    enc_in = sam2_image(img)
    stages["sam2_encoder.image"] = stats(enc_in)
    hr0, hr1, emb = sess["sam2_encoder"].run(["high_res_feats_0", "high_res_feats_1", "image_embed"], {"image": enc_in})
    raw["sam2_encoder.high_res_feats_0"] = stats(hr0)
    raw["sam2_encoder.high_res_feats_1"] = stats(hr1)
    raw["sam2_encoder.image_embed"] = stats(emb)
    det_out = []
    if dets:
        pc, pl, mi, hm = sam2_prompts([d["box"] for d in dets], W, H)
        dfeeds = {"image_embed": emb, "high_res_feats_0": hr0, "high_res_feats_1": hr1,
                  "point_coords": pc, "point_labels": pl, "mask_input": mi, "has_mask_input": hm}
        for k in ["point_coords", "point_labels", "mask_input", "has_mask_input"]:
            stages["sam2_decoder." + k] = stats(dfeeds[k])
        masks, ious = sess["sam2_decoder"].run(["masks", "iou_predictions"], dfeeds)
        raw["sam2_decoder.masks"] = stats(masks)
        raw["sam2_decoder.iou_predictions"] = stats(ious)
        mmin = np.inf
        full_masks, mask_idx = [], []
        for b in range(len(dets)):
            k = int(np.argmax(ious[b]))        # DovSG: index = np.argmax(scores)
            up = interp_bilinear(masks[b, k], H, W)   # SAM2Transforms.postprocess_masks
            mmin = min(mmin, float(np.min(np.abs(up))))
            full_masks.append(up > 0)          # mask_threshold 0.0
            mask_idx.append(k)
        margins["upsampled_mask_logit_abs_min"] = mmin
        # 4. CLIP
        plains, maskeds, crops = [], [], []
        cmargin = 1.0
        for d, m in zip(dets, full_masks):
            (x0, y0, x1, y1), rawc = clip_crop_box(d["box"], W, H)
            cmargin = min(cmargin, min(abs((v % 1.0) - 0.5) for v in rawc))
            crop = img[y0:y1, x0:x1]
            mcrop = crop * m[y0:y1, x0:x1][:, :, None].astype(np.uint8)
            plains.append(clip_input(crop))
            maskeds.append(clip_input(mcrop))
            crops.append([x0, y0, x1, y1])
        margins["crop_coord_frac_vs_half"] = cmargin
        P = np.stack(plains).astype(F32)
        M = np.stack(maskeds).astype(F32)
        stages["clip_image.image.plain"] = stats(P)
        stages["clip_image.image.masked"] = stats(M)
        (ep,) = sess["clip_image"].run(["embedding"], {"image": P})
        (em,) = sess["clip_image"].run(["embedding"], {"image": M})
        raw["clip_image.embedding.plain"] = stats(ep)
        raw["clip_image.embedding.masked"] = stats(em)
        feat = (F32(MASKED_WEIGHT) * l2n(em) + F32(1.0 - MASKED_WEIGHT) * l2n(ep)).astype(F32)
        for i, d in enumerate(dets):
            m = full_masks[i]
            det_out.append({
                "query": d["query"],
                "box": [float(v) for v in d["box"]],
                "score": float(d["score"]),
                "class": d["class"],
                "phrase": d["phrase"],
                "mask_index": mask_idx[i],
                "mask_area": int(m.sum()),
                "mask_sha256": hashlib.sha256(np.ascontiguousarray(m.astype(np.uint8)).tobytes()).hexdigest(),
                "plain_crop": crops[i],
                "feature": [float(v) for v in feat[i]],
            })
    result.update(stages=stages, raw=raw, margins=margins, detections=det_out)
    return result


def main():
    import onnxruntime as ort
    import tokenizers
    import PIL
    tag_list, thr = read_lists()
    sess = sessions()
    tok = load_tokenizer()
    fx_dir = os.path.join(HERE, "fixtures")
    fixtures = []
    for name in sorted(os.listdir(fx_dir)):
        if not name.endswith(".png"):
            continue
        img = load_rgb(os.path.join(fx_dir, name))
        r = run_chain(img, sess, tag_list, thr, tok)
        H, W = img.shape[:2]
        rec = {"file": "fixtures/" + name, "width": W, "height": H}
        rec.update(r)
        fixtures.append(rec)
        unmatched = [c["phrase"] for c in r["candidates"] if c["class"] is None]
        dropped_tags = [t for t in r["tags"] if t not in r["classes"]]
        print(f"{name} {W}x{H}: tags={r['tags']}")
        print(f"   dropped tags={dropped_tags}  L={len(r['input_ids'])}")
        print(f"   candidates={len(r['candidates'])} nms_removed={len(r['nms_removed'])} "
              f"unmatched(all candidates)={unmatched} final={len(r['detections'])}")
        for d in r["detections"]:
            print(f"     {d['class']!r:16} {d['score']:.3f} phrase={d['phrase']!r} k={d['mask_index']} area={d['mask_area']}")
        print(f"   margins={r['margins']}")
    out = {
        "producer": {"script": "models/tiny/reference.py", "numpy": np.__version__, "pillow": PIL.__version__,
                     "onnxruntime": ort.__version__, "tokenizers": tokenizers.__version__},
        "lists": {"remove_substrings": REMOVE_SUBSTRINGS, "add_classes": ADD_CLASSES,
                  "source": "DovSG RamGroundingDinoSAM2ClipDataset.remove_classes / add_classes"},
        "thresholds": {"box_threshold": BOX_THRESHOLD, "text_threshold": TEXT_THRESHOLD,
                       "nms_threshold": NMS_THRESHOLD, "clip_padding": CLIP_PADDING,
                       "masked_weight": MASKED_WEIGHT, "mask_threshold": 0.0},
        "fixtures": fixtures,
        "bad_models": [
            {"file": "bad/detector_renamed_input_ids.onnx", "model": "detector",
             "defect": "input `input_ids` renamed to `token_ids` (otherwise the good detector)"},
            {"file": "bad/tagger_float64_input.onnx", "model": "tagger",
             "defect": "input `image` is float64 (tensor(double)) instead of float32"},
            {"file": "bad/clip_image_rank3_input.onnx", "model": "clip_image",
             "defect": "input `image` has rank 3 [N,3,50176] instead of rank 4 [N,3,224,224]"},
            {"file": "bad/not_onnx.onnx", "model": "any",
             "defect": "1024 random bytes, not an ONNX protobuf (onnxruntime: INVALID_PROTOBUF)"},
        ],
    }
    with open(os.path.join(HERE, "reference.json"), "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
