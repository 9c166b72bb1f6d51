#!/usr/bin/env bash
# Puts ONNX Runtime's CPU library (libonnxruntime.so.1.32.0, 35 MB, plus the providers shim)
# in DIR (default models/onnxruntime), taken from the PyPI wheel onnxruntime==1.32.0 (no Python
# onnxruntime is installed: `pip download --no-deps`, then the wheel's onnxruntime/capi/).
# dovsg loads it at run time (ort's load-dynamic; perception.onnx.library or ORT_DYLIB_PATH
# name another one, e.g. the GPU build on the robot). Idempotent and race-free like
# fetch_minilm.sh: an flock on DIR.lock; a caller that waited finds the files there.
# Usage: models/fetch_onnxruntime.sh [DIR]
set -euo pipefail
if [ $# -ge 1 ]; then
  mkdir -p "$(dirname "$1")"
  cd "$(dirname "$1")"
  dir=$(basename "$1")
else
  cd "$(dirname "$0")"
  dir=onnxruntime
fi
exec 9>"$dir.lock"
flock 9
version=1.32.0
lib=libonnxruntime.so.$version
size=34824680
if [ -f "$dir/$lib" ] && [ "$(stat -c %s "$dir/$lib")" = $size ]; then
  echo "models: $dir/$lib present"
  exit 0
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download --quiet --disable-pip-version-check --no-deps --dest "$tmp" \
  "onnxruntime==$version"
python3 - "$tmp" "$lib" <<'PY'
import glob, os, sys, zipfile
tmp, lib = sys.argv[1], sys.argv[2]
wheel = glob.glob(tmp + "/onnxruntime-*.whl")[0]
os.makedirs(tmp + "/x")
with zipfile.ZipFile(wheel) as z:
    for name in (lib, "libonnxruntime_providers_shared.so"):
        with z.open("onnxruntime/capi/" + name) as src, open(tmp + "/x/" + name, "wb") as dst:
            dst.write(src.read())
PY
[ "$(stat -c %s "$tmp/x/$lib")" = $size ] || { echo "models: $lib has an unexpected size" >&2; exit 1; }
rm -rf "$dir.part" && mv "$tmp/x" "$dir.part"
rm -rf "$dir" && mv "$dir.part" "$dir"
echo "models: fetched $dir/$lib (onnxruntime==$version)"
