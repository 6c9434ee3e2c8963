"""Hostile files, built byte by byte here (no writer of ours is trusted to make a bad file).

Every builder returns bytes (or writes one file) that attacks one reader: a glTF that
points outside its buffer, a count with nothing behind it, nesting deeper than a parser's
stack, an MCAP chunk that inflates a thousandfold, a take whose times span centuries.
"""

from __future__ import annotations

import json
import struct

GIB = 2**30

# ----------------------------------------------------------------------------- glTF


def glb(doc: dict | str, bin_chunk: bytes = b"") -> bytes:
    """A GLB container around `doc` (a dict, or JSON text written as is) and a BIN chunk."""
    js = (doc if isinstance(doc, str) else json.dumps(doc, separators=(",", ":"))).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if bin_chunk:
        bin_chunk += b"\0" * (-len(bin_chunk) % 4)
        body += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def triangle_doc(n_triangles: int = 1) -> tuple[dict, bytes]:
    """A valid glTF of `n_triangles` separate triangles (non-indexed), POSITION = accessor 0
    over bufferView 0. Returns (doc, bin)."""
    verts = []
    for k in range(n_triangles):
        x = float(k)
        verts += [(x, 0.0, 0.0), (x + 1.0, 0.0, 0.0), (x, 1.0, 0.0)]
    data = b"".join(struct.pack("<3f", *v) for v in verts)
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(data)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(data)}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(verts), "type": "VEC3",
                       "min": [0.0, 0.0, 0.0], "max": [float(n_triangles), 1.0, 0.0]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 4}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    return doc, data


def gltf_negative_stride() -> bytes:
    """POSITION read with byteStride -4 000 000 from 24 bytes into a 36-byte view: the
    rows lie megabytes before the buffer (a bounds check that assumes stride > 0 passes)."""
    doc, data = triangle_doc()
    doc["bufferViews"][0]["byteStride"] = -4_000_000
    doc["accessors"][0]["byteOffset"] = 24
    return glb(doc, data)


def gltf_huge_count() -> bytes:
    """POSITION with 2^28 vertices and no bufferView: 3 GiB of zeros from a 300-byte file."""
    doc, data = triangle_doc()
    doc["accessors"][0] = {"componentType": 5126, "count": 2**28, "type": "VEC3"}
    return glb(doc, data)


def gltf_shared_target_bomb(targets: int = 20_000, triangles: int = 2_000) -> bytes:
    """`targets` morph targets that all name one dense displacement accessor of every vertex
    (6 000 of them): ~0.6 MB of file, 1.4 GB once every target is densified."""
    doc, data = triangle_doc(triangles)
    v = 3 * triangles
    disp = struct.pack("<f", 0.01) * (3 * v)
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(data), "byteLength": len(disp)})
    doc["accessors"].append({"bufferView": 1, "componentType": 5126, "count": v, "type": "VEC3",
                             "min": [0.01] * 3, "max": [0.01] * 3})
    doc["buffers"][0]["byteLength"] = len(data) + len(disp)
    doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": 1}] * targets
    doc["meshes"][0]["weights"] = [0.0] * targets
    return glb(doc, data + disp)


def deep_json(depth: int = 100_000, inner: str = "0") -> str:
    """``[[[…0…]]]`` nested `depth` deep (as text: json.dumps itself cannot make it)."""
    return "[" * depth + inner + "]" * depth


def gltf_deep_json(depth: int = 100_000) -> bytes:
    """A valid triangle whose root ``extras`` nest 100 000 arrays deep."""
    doc, data = triangle_doc()
    text = json.dumps(doc, separators=(",", ":"))
    return glb(text[:-1] + ',"extras":' + deep_json(depth) + "}", data)


# ----------------------------------------------------------------------------- meshes


def obj_index_overflow() -> bytes:
    """A face naming vertex 4294967299: cast to int32 it is vertex 2, a valid-looking face."""
    return b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4294967299\n"


def ply_no_faces() -> bytes:
    """A PLY with three vertices and ``element face 0``: a point cloud, not a mesh."""
    return (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            b"element face 0\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n")


# ----------------------------------------------------------------------------- MCAP

SAMPLES_SCHEMA = json.dumps({"type": "object"}).encode()


def _records(*records) -> bytes:
    from mcap.data_stream import RecordBuilder

    b = RecordBuilder()
    for r in records:
        r.write(b)
    return b.end()


def mcap_file(*records) -> bytes:
    """Magic, a Header, `records`, DataEnd, Footer, magic: an MCAP with no summary."""
    from mcap.records import DataEnd, Footer, Header

    magic = b"\x89MCAP0\r\n"
    return (magic + _records(Header(profile="", library="hostile"), *records, DataEnd(data_section_crc=0),
                             Footer(summary_start=0, summary_offset_start=0, summary_crc=0)) + magic)


def zstd_rle_frame(size: int, content_size: bool = True) -> bytes:
    """A zstd frame of `size` zero bytes as RLE blocks (4 bytes per 128 KiB), by hand.

    content_size : the frame header says `size` (single segment); else it says nothing and
    has a 1 MiB window, so a decoder only learns the size by inflating it all."""
    block = 128 * 1024
    if content_size:
        out = [struct.pack("<I", 0xFD2FB528), bytes([0xE0]), struct.pack("<Q", size)]
    else:
        out = [struct.pack("<I", 0xFD2FB528), bytes([0x00]), bytes([(20 - 10) << 3])]  # window 2^20
    left = size
    while left:
        n = min(block, left)
        left -= n
        header = (1 if not left else 0) | (1 << 1) | (n << 3)  # last?, RLE block, its size
        out.append(struct.pack("<I", header)[:3] + b"\0")
    return b"".join(out)


def mcap_zstd_bomb(size: int = GIB, declared: int | None = None) -> bytes:
    """One zstd chunk of ~33 KB that inflates to `size` bytes. declared : what the chunk header
    says (default: the truth, and the frame says it too; else a frame that does not say)."""
    from mcap.records import Chunk

    frame = zstd_rle_frame(size, content_size=declared is None)
    chunk = Chunk(compression="zstd", data=frame, message_start_time=0, message_end_time=0,
                  uncompressed_crc=0, uncompressed_size=size if declared is None else declared)
    return mcap_file(chunk)


def write_take(path, messages: list[tuple[str, int, bytes]], *, devices=("glove",),
               topics: dict[str, str] | None = None, compression: str = "zstd") -> None:
    """An MCAP take written with the mcap library: `devices` are channels of the samples schema,
    `topics` {topic: schema name} other channels; messages are (topic, log ns, raw data bytes)."""
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE)
        w.start(profile="", library="hostile")
        sid = w.register_schema("mimesys.Samples", "jsonschema", SAMPLES_SCHEMA)
        ids = {d: w.register_channel(d, "json", sid, metadata={"url": "sim://glove"}) for d in devices}
        for topic, name in (topics or {}).items():
            tid = w.register_schema(name, "jsonschema", b"{}")
            ids[topic] = w.register_channel(topic, "json", tid)
        for topic, t, data in messages:
            w.add_message(ids[topic], log_time=t, publish_time=t, data=data)
        w.finish()


def samples(value: float = 0.5, channel: str = "thumb") -> bytes:
    return json.dumps({"samples": [{"channel": channel, "value": value}]}).encode()


def show_info(**fields) -> bytes:
    info = {"fps": 30.0, "motions": ["m0", "m1"], "devices": {"glove": "sim://glove"}}
    info.update(fields)
    return json.dumps(info).encode()


# ----------------------------------------------------------------------------- text


def long_chain(terms: int = 1000) -> str:
    """``g.a+g.a+…`` with `terms` terms: no parenthesis, a tree `terms` deep."""
    return "+".join(["g.a"] * terms)


def deep_toml(depth: int = 100_000) -> str:
    return "x = " + "[" * depth + "]" * depth + "\n"


def livelink_csv_huge_field(size: int = 200_000) -> bytes:
    """A Live Link Face CSV whose second row holds one field longer than csv's 128 KiB limit."""
    return (b"Timecode,BlendShapeCount,EyeBlinkLeft\n00:00:00:00.000,1,0.5\n"
            b"00:00:00:01.000,1," + b"9" * size + b"\n")
