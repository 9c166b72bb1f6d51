"""Reads every message of an MCAP bag with mcap_ros2 (full CDR decode) and prints
{"seconds", "messages", "payload_bytes"} as JSON: the baseline of benches/bag_read.rs.

Usage: python3 bench_read.py FILE
"""
import json
import sys
import time

from mcap_ros2.reader import read_ros2_messages


def main(path):
    t0 = time.perf_counter()
    n = 0
    payload = 0
    for m in read_ros2_messages(path):
        n += 1
        data = getattr(m.ros_msg, "data", b"")
        payload += len(data)
    dt = time.perf_counter() - t0
    json.dump({"seconds": dt, "messages": n, "payload_bytes": payload}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
