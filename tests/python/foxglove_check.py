"""Independent check of `dovsg export --foxglove`: reads the MCAP with Foxglove's Python `mcap`,
decodes CDR channels with `mcap_ros2`'s decoder from the ros2msg schema the file carries, and
JSON channels with `json`, validating each against the JSON Schema the file carries (the
`jsonschema` package when installed, else a small validator of the keywords used: type,
properties, required, items, enum). Prints one JSON document:
{"channels": {topic: {schema, schema_encoding, message_encoding}},
 "scene": [{"id", "frame_id", "cubes", "texts", "lines"}], "scene_valid": bool,
 "cloud": {"width", "height", "fields", "point_step", "points": [[x, y, z, rgb_bits]] (first 5)}}

Usage: python3 foxglove_check.py FILE
"""
import json
import struct
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

TYPES = {
    "object": dict,
    "array": list,
    "string": str,
    "boolean": bool,
}


def valid(schema, v):
    t = schema.get("type")
    if t in TYPES and not isinstance(v, TYPES[t]):
        return False
    if t == "number" and (isinstance(v, bool) or not isinstance(v, (int, float))):
        return False
    if t == "integer" and (isinstance(v, bool) or not isinstance(v, int)):
        return False
    if "enum" in schema and v not in schema["enum"]:
        return False
    if isinstance(v, dict):
        if any(k not in v for k in schema.get("required", [])):
            return False
        for k, s in schema.get("properties", {}).items():
            if k in v and not valid(s, v[k]):
                return False
    if isinstance(v, list) and "items" in schema:
        return all(valid(schema["items"], x) for x in v)
    return True


def check(schema, msg):
    try:
        import jsonschema  # noqa: F401 (optional)
    except ImportError:
        return valid(schema, msg)
    try:
        jsonschema.validate(msg, schema)
        return True
    except jsonschema.ValidationError:
        return False


def main(path):
    out = {"channels": {}, "scene": [], "scene_valid": None, "cloud": None}
    factory = DecoderFactory()
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            out["channels"][channel.topic] = {
                "schema": schema.name,
                "schema_encoding": schema.encoding,
                "message_encoding": channel.message_encoding,
            }
            if channel.message_encoding == "json":
                msg = json.loads(message.data)
                out["scene_valid"] = check(json.loads(schema.data), msg)
                for e in msg["entities"]:
                    out["scene"].append(
                        {
                            "id": e["id"],
                            "frame_id": e["frame_id"],
                            "cubes": len(e["cubes"]),
                            "texts": [t["text"] for t in e["texts"]],
                            "lines": sum(len(l["points"]) // 2 for l in e["lines"]),
                        }
                    )
            elif channel.message_encoding == "cdr":
                decode = factory.decoder_for("cdr", schema)
                m = decode(message.data)
                data = bytes(m.data)
                points = [
                    list(struct.unpack_from("<fffI", data, i * m.point_step))
                    for i in range(min(5, m.width * m.height))
                ]
                out["cloud"] = {
                    "width": m.width,
                    "height": m.height,
                    "frame_id": m.header.frame_id,
                    "fields": [[p.name, p.offset, p.datatype, p.count] for p in m.fields],
                    "point_step": m.point_step,
                    "points": points,
                }
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
