#!/usr/bin/env bash
# Seeds for the fuzz targets: the rosbag2 sample bags, bags dovsg writes in the tests, and
# CDR payloads cut out of them; the default and fixture configs; a small real store (needs
# `cargo +nightly fuzz build --fuzz-dir tests/fuzz -s none` first, for the memory_store binary, which writes the store seed).
# Usage: tests/fuzz/make_corpus.sh OUT_DIR
set -euo pipefail
out=${1:?usage: make_corpus.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out/bag_reader" "$out/cdr_decode"
cp "$here"/../data/rosbag2-mcap/*.mcap "$out/bag_reader/"
python3 "$here/../python/mcap_write.py" "$out/bag_reader/py-zstd.mcap" zstd > /dev/null
python3 "$here/../python/mcap_write.py" "$out/bag_reader/py-lz4.mcap" lz4 > /dev/null
python3 "$here/../python/mcap_write.py" "$out/bag_reader/py-none.mcap" none > /dev/null
python3 - "$out" <<'PY'
import sys, os
from mcap.reader import make_reader
out = sys.argv[1]
n = 0
for f in sorted(os.listdir(os.path.join(out, "bag_reader"))):
    with open(os.path.join(out, "bag_reader", f), "rb") as fh:
        for _, ch, msg in make_reader(fh).iter_messages():
            for sel in range(36):
                with open(os.path.join(out, "cdr_decode", f"seed{n}_{sel}"), "wb") as o:
                    o.write(bytes([sel]) + msg.data)
            n += 1
            if n > 40:
                break
PY
mkdir -p "$out/config_toml" "$out/memory_store"
cp "$here"/../../config/default.toml "$out/config_toml/default.toml"
cp "$here"/../config/*.toml "$out/config_toml/"
# A real two-version store, written by the crate's own store code.
DOVSG_FUZZ_WRITE_STORE_SEED="$out/memory_store/two-versions.sqlite" \
  "$here/target/x86_64-unknown-linux-gnu/release/memory_store"
