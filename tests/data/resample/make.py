#!/usr/bin/env python3
"""Reference outputs for `src/perception/resample.rs`, made by Pillow and numpy.

    python make.py            # Pillow >= 13: every fixture and cases.txt
    python make.py --legacy   # Pillow <= 12: only the `*_pil12.raw` files, and a check
                              # that every order-independent u8 fixture is unchanged

Pillow 13 (python-pillow/Pillow#9549) runs the vertical pass first when the height
shrinks by more than twice as much as the width; Pillow <= 12 always runs the horizontal
pass first. Cases where the two orders differ are stored once per version.

Made with pillow 13.0.0 / 12.3.0 and numpy 2.4 (CPython 3.11, x86-64). Files are raw,
little-endian, row-major: `.raw` u8 HWC RGB, `.f32` float32 (CHW for colour). Outputs too
large to keep are stored as the FNV-1a 64 of their bytes; their source, `pattern`, is a
formula the Rust test recomputes (see `pattern()`).

cases.txt, one case a line:
    u8    SRC IN_W IN_H OUT_W OUT_H FILTER ORDER EXPECT    Image.resize of an RGB image
    f32aa SRC IN_W IN_H OUT_W OUT_H CHANS          EXPECT  mode "F" BILINEAR of each
                                                           channel (CHANS: rgb or g) of
                                                           SRC / 255
    up    SRC IN_W IN_H OUT_W OUT_H                EXPECT  align_corners=False bilinear
    norm  SRC IN_W IN_H                            EXPECT  (x / 255 - mean) / std, CHW
SRC is a file or `pattern` (made at IN_W x IN_H); ORDER is `any` (both pass orders give these bytes), `pil13`
or `pil12`; EXPECT is a file or `fnv:<16 hex digits>`.
"""

import os
import sys

import numpy as np
import PIL
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
LEGACY = "--legacy" in sys.argv[1:]
MAJOR = int(PIL.__version__.split(".")[0])
MEAN = np.array([0.485, 0.456, 0.406], np.float32)
STD = np.array([0.229, 0.224, 0.225], np.float32)
FILTERS = {"bilinear": Image.Resampling.BILINEAR, "bicubic": Image.Resampling.BICUBIC}


def pattern(w, h):
    """A chirp with texture: smooth at the top left, aliasing-prone towards the bottom right."""
    y, x = np.mgrid[0:h, 0:w].astype(np.uint32)
    chans = [(x * x * 3 + y * y * 5 + x * y * 7 + c * 85 + ((x * 13 ^ y * 29) & 63)) & 255
             for c in range(3)]
    return np.stack(chans, axis=-1).astype(np.uint8)


def fnv1a64(data):
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return f"fnv:{h:016x}"


def vertical_first(w, h, ow, oh):
    """Pillow 13's rule (ImagingResampleInner), applied only when both passes run."""
    return ow != w and oh != h and (h - oh) > 0 and (h - oh) > (w - ow) * 2


def write(name, data):
    with open(os.path.join(HERE, name), "wb") as f:
        f.write(data)


def load_or_make_sources():
    rng = np.random.default_rng(20240612)
    srcs = {"pattern": pattern(640, 480), "pattern160": pattern(160, 120)}
    srcs["a37x23"] = rng.integers(0, 256, (23, 37, 3), dtype=np.uint8)
    yy, xx = np.mgrid[0:48, 0:64]
    grad = np.stack([xx * 4, yy * 5, (xx + yy) * 2], axis=-1) + rng.normal(0, 12, (48, 64, 3))
    srcs["b64x48"] = np.clip(np.rint(grad), 0, 255).astype(np.uint8)
    srcs["c23x37"] = rng.integers(0, 256, (37, 23, 3), dtype=np.uint8)
    srcs["d1x1"] = np.array([[[200, 17, 99]]], np.uint8)
    for name in ("a37x23", "b64x48", "c23x37", "d1x1"):
        path = f"src_{name}.raw"
        if LEGACY:  # the sources are the ones on disk, byte for byte
            with open(os.path.join(HERE, path), "rb") as f:
                srcs[name] = np.frombuffer(f.read(), np.uint8).reshape(srcs[name].shape)
        else:
            write(path, srcs[name].tobytes())
    return srcs


# (source, out_w, out_h, filters, keep raw)
U8_CASES = [
    ("a37x23", 16, 16, "both", True),      # down, non-integer scales
    ("a37x23", 60, 40, "both", True),      # up, non-integer scales
    ("a37x23", 40, 9, "both", True),       # wider and much shorter: Pillow 13 goes vertical first
    ("a37x23", 1, 1, "both", True),
    ("b64x48", 107, 80, "both", True),     # up by 1.67
    ("b64x48", 64, 20, "both", True),      # vertical pass only
    ("b64x48", 30, 48, "both", True),      # horizontal pass only
    ("b64x48", 48, 12, "both", True),      # both shrink, height by more: vertical first in 13
    ("c23x37", 224, 360, "both", False),   # CLIP-like upscale of a small crop
    ("d1x1", 5, 3, "both", True),
    ("pattern", 384, 384, "both", False),  # the detector's input
    ("pattern", 1066, 800, "both", False),  # the segmenter's long side
    ("pattern", 224, 224, "bicubic", False),
    ("pattern", 640, 120, "bilinear", False),  # vertical only, by 4
]
F32_CASES = [("a37x23", 16, 16), ("a37x23", 50, 31), ("b64x48", 30, 20), ("b64x48", 64, 20),
             ("pattern160", 96, 96)]
UP_CASES = [(16, 16, 37, 29), (29, 37, 16, 16), (16, 16, 16, 40)]


def torch_bilinear(src, oh, ow):
    """F.interpolate(mode="bilinear", align_corners=False, antialias=False) in float32, as
    aten's compute_source_index_and_lambda and the 2-D Interpolate loop compute it."""
    def axis(insize, outsize):
        if insize == outsize:
            i = np.arange(outsize)
            return i, i, np.ones(outsize, np.float32), np.zeros(outsize, np.float32)
        scale = np.float32(insize) / np.float32(outsize)
        real = scale * (np.arange(outsize).astype(np.float32) + np.float32(0.5)) - np.float32(0.5)
        real = np.where(real < 0, np.float32(0), real).astype(np.float32)
        i0 = np.minimum(np.floor(real).astype(np.int64), insize - 1)
        l1 = np.clip(real - i0.astype(np.float32), np.float32(0), np.float32(1)).astype(np.float32)
        i1 = i0 + (i0 < insize - 1)
        return i0, i1, (np.float32(1) - l1).astype(np.float32), l1
    y0, y1, wy0, wy1 = axis(src.shape[0], oh)
    x0, x1, wx0, wx1 = axis(src.shape[1], ow)
    t0 = src[y0][:, x0] * wx0 + src[y0][:, x1] * wx1
    t1 = src[y1][:, x0] * wx0 + src[y1][:, x1] * wx1
    return (t0 * wy0[:, None] + t1 * wy1[:, None]).astype(np.float32)


def main():
    if LEGACY != (MAJOR <= 12):
        sys.exit(f"Pillow {PIL.__version__}: run without --legacy on >= 13, with it on <= 12")
    srcs = load_or_make_sources()
    lines = []
    unchanged = changed = 0
    for src, ow, oh, filters, keep in U8_CASES:
        img = srcs[src]
        h, w = img.shape[:2]
        src_field = src if src.startswith("pattern") else f"src_{src}.raw"
        order_dep = vertical_first(w, h, ow, oh)
        for fname in (["bilinear", "bicubic"] if filters == "both" else [filters]):
            out = np.asarray(Image.fromarray(img).resize((ow, oh), FILTERS[fname])).tobytes()
            base = f"u8_{src}_{ow}x{oh}_{fname}"
            if order_dep:
                tag = "pil12" if LEGACY else "pil13"
                write(f"{base}_{tag}.raw", out)
                for t in ("pil13", "pil12"):
                    lines.append(f"u8 {src_field} {w} {h} {ow} {oh} {fname} {t} {base}_{t}.raw")
                continue
            expect = f"{base}.raw" if keep else fnv1a64(out)
            if LEGACY:  # the same bytes from the older Pillow?
                if keep:
                    with open(os.path.join(HERE, expect), "rb") as f:
                        same = f.read() == out
                else:
                    same = any(expect in line for line in open(os.path.join(HERE, "cases.txt")))
                unchanged += same
                changed += not same
                continue
            if keep:
                write(expect, out)
            lines.append(f"u8 {src_field} {w} {h} {ow} {oh} {fname} any {expect}")
    if LEGACY:
        print(f"Pillow {PIL.__version__}: {unchanged} order-independent u8 fixtures unchanged, "
              f"{changed} changed")
        sys.exit(1 if changed else 0)

    for src, ow, oh in F32_CASES:
        img = srcs[src]
        h, w = img.shape[:2]
        chans = img.transpose(2, 0, 1).astype(np.float32) / np.float32(255)
        keep = "g" if src == "pattern160" else "rgb"
        if keep == "g":
            chans = chans[1:2]  # one channel keeps the file small
        out = np.stack([np.asarray(Image.fromarray(ch).resize((ow, oh), Image.Resampling.BILINEAR))
                        for ch in chans]).astype("<f4")
        name = f"f32aa_{src}_{ow}x{oh}.f32"
        write(name, out.tobytes())
        src_field = "pattern" if src.startswith("pattern") else f"src_{src}.raw"
        lines.append(f"f32aa {src_field} {w} {h} {ow} {oh} {keep} {name}")

    rng = np.random.default_rng(7)
    for k, (ih, iw, oh, ow) in enumerate(UP_CASES):
        logits = rng.uniform(-4, 4, (ih, iw)).astype(np.float32)
        sname = f"up_src{k}_{iw}x{ih}.f32"
        write(sname, logits.astype("<f4").tobytes())
        name = f"up_{iw}x{ih}_{ow}x{oh}.f32"
        write(name, torch_bilinear(logits, oh, ow).astype("<f4").tobytes())
        lines.append(f"up {sname} {iw} {ih} {ow} {oh} {name}")

    img = srcs["a37x23"]
    x = img.transpose(2, 0, 1).astype(np.float32) / np.float32(255)
    norm = ((x - MEAN[:, None, None]) / STD[:, None, None]).astype("<f4")
    write("norm_a37x23.f32", norm.tobytes())
    lines.append("norm src_a37x23.raw 37 23 norm_a37x23.f32")

    with open(os.path.join(HERE, "cases.txt"), "w") as f:
        f.write(f"# made by make.py with pillow {PIL.__version__}, numpy {np.__version__}\n")
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
