#!/usr/bin/env python3
"""Generate testvectors/bifs/: BIFS scenes this project writes, with their expected decodes.

For every vector NAME:

* ``NAME.source.bt`` or ``NAME.source.json``: the scene (BT text or scene JSON);
* ``NAME.bifs``: fbacodec's encoding of that source with the options in the manifest;
* ``NAME.decoded.json``: the scene JSON of decoding ``NAME.bifs`` (quantised values are the
  quantiser's reconstruction);
* ``manifest.json``: per vector the files, the encode options, sizes, SHA-256 and what it covers.

``tests/test_bifs_testvectors.py`` checks on every run that each ``.bifs`` decodes to its
``.decoded.json`` and that re-encoding the source with the manifest's options gives the same
bytes.  Run this script only when the codec's output is meant to change, and review the diff:

    python scripts/make_bifs_vectors.py            # (re)write testvectors/bifs/
    python scripts/make_bifs_vectors.py --check    # compare with what is there, write nothing
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fbacodec.containers.stream import EncodedStream
from fbacodec.scene.btdump import write_bt  # noqa: E402
from fbacodec.containers.bifsfile import write_bifs_file  # noqa: E402
from fbacodec.scene.files import read_bifs_stream  # noqa: E402
from fbacodec.scene.model import AccessUnit, FieldReplace, NodeReplace  # noqa: E402
from fbacodec.scene.scenejson import scene_to_json  # noqa: E402
from fbacodec.models import synthetic_body, synthetic_face  # noqa: E402
from fbacodec.scene.stats import bifs_stats  # noqa: E402
from fbacodec.scene.files import encode_scene, parse_scene  # noqa: E402

OUT = ROOT / "testvectors" / "bifs"


def _body_with_commands():
    s = synthetic_body(4, 5)
    root = s.access_units[0].commands[0].root
    body = root.fields["children"][0]
    bap = body.fields["bap"]
    s.access_units.append(AccessUnit(40, [FieldReplace(bap.node_id, "l_elbow_flexion", 20000)],
                                     False))
    s.access_units.append(AccessUnit(80, [FieldReplace(bap.node_id, "r_elbow_flexion", -20000),
                                          FieldReplace(bap.node_id, "l_shoulder_flexion", 15000)],
                                     False))
    torso = body.fields["bdp"].fields["bodySceneGraph"][0].fields["children"][0]
    s.access_units.append(AccessUnit(120, [NodeReplace(torso.node_id, None)], False))
    return s


def _pmf_face():
    return synthetic_face(64, quantised=True, pmf_layout=True, with_tables=False, position_bits=11,
                          texture_bits=10)


def _pmf_face_ids():
    """The predictive face with every predictable field's node DEF'd, so that explicit
    per-field parameters (``pmf_fields``, keyed by node ID) can address them."""
    s = _pmf_face()
    nodes, seen = [], set()

    def walk(n):
        if id(n) in seen:
            return
        seen.add(id(n))
        nodes.append(n)
        for v in n.fields.values():
            for x in (v if isinstance(v, list) else [v]):
                if hasattr(x, "fields"):
                    walk(x)
    # only under the QP (faceSceneGraph): FDP.textureCoord is not quantised, hence not predictable
    fdp = s.access_units[0].commands[0].root.fields["children"][0].fields["fdp"]
    for n in fdp.fields["faceSceneGraph"]:
        walk(n)
    next_id = max(n.node_id or 0 for n in _all_nodes(s)) + 1
    for n in nodes:
        if n.node_id is None and (n.type == "TextureCoordinate" or
                                  (n.type == "IndexedFaceSet" and "coordIndex" in n.fields)):
            n.node_id, n.name = next_id, f"PMF{next_id}"
            next_id += 1
    s.config.node_id_bits = max(1, (next_id - 1).bit_length())
    return s


def _pmf_fields(stream, params: dict) -> list:
    """[[node_id, field, params], ...] for every predictable field of the DEF'd nodes."""
    out = []
    for n in _all_nodes(stream):
        if n.node_id is None:
            continue
        if n.type in ("Coordinate", "TextureCoordinate") and n.fields.get("point"):
            out.append([n.node_id, "point", params])
        elif n.type == "IndexedFaceSet" and n.fields.get("coordIndex"):
            out.append([n.node_id, "coordIndex", params])
    return sorted(out, key=lambda e: (e[0], e[1]))


def _all_nodes(stream):
    seen, out = set(), []

    def walk(n):
        if id(n) in seen:
            return
        seen.add(id(n))
        out.append(n)
        for v in n.fields.values():
            for x in (v if isinstance(v, list) else [v]):
                if hasattr(x, "fields"):
                    walk(x)
    for au in stream.access_units:
        for c in au.commands:
            if getattr(c, "root", None) is not None:
                walk(c.root)
    return out


#: name -> (description, scene factory, source file stem, source kind, encode options); vectors
#: with the same stem share one source file
VECTORS = {
    "face_small": ("synthetic face, 64-vertex mesh, 84 feature points, 66 FaceDefTables "
                   "(FaceDefMesh + FaceDefTransform), FIT; no quantisation",
                   lambda: synthetic_face(64, with_fit=True), "face_small", "bt", {}),
    "face_quantised": ("the same face with a QuantizationParameter scoped to faceSceneGraph "
                       "(position3D 12 bits, texture coordinates 12 bits, normalQuant FALSE): "
                       "linear quantisation, category 13 ints, per-mesh QP14 coordIndex bits",
                       lambda: synthetic_face(64, quantised=True, position_bits=12),
                       "face_quantised", "bt", {}),
    "body": ("synthetic body (v2 nodes through the v1 escape): Body, BDP with three segments, "
             "two BodyDefTables, BAP; AUs at 40/80 ms with FieldReplace on the BAP, at 120 ms "
             "a NodeReplace by NULL", _body_with_commands, "body", "bt", {}),
    "body_names": ("the body under a QP (position3D 12 bits) with DEF names transmitted "
                   "(useNames, MP4Box -def)", lambda: synthetic_body(4, 5, quantised=True),
                   "body_names", "bt", {"use_names": True}),
    "pmf_auto": ("predictive MF fields (BIFSv2Config usePredictiveMFField): mesh points, "
                 "texture coordinates and coordIndex of a quantised face, the encoder's own "
                 "choice of intraMode and parameters (bifs.md 5.5)", _pmf_face, "pmf_face",
                 "json", {"predictive": True}),
    "pmf_intra0": ("predictive MF fields forced to intraMode 0", _pmf_face, "pmf_face", "json",
                   {"predictive": True, "pmf_intra_mode": 0}),
    "pmf_intra1": ("predictive MF fields in intraMode 1 (intraInterval 16), explicit per-field "
                   "parameters (the predictable nodes DEF'd)", _pmf_face_ids, "pmf_face_ids",
                   "json", {"predictive": True,
                            "pmf_fields": {"intra_mode": 1, "intra_interval": 16}}),
    "pmf_intra2": ("predictive MF fields forced to intraMode 2", _pmf_face, "pmf_face", "json",
                   {"predictive": True, "pmf_intra_mode": 2}),
}


def _json_text(obj, compact: bool = True) -> str:
    if compact:        # one access unit / command per line keeps diffs readable and files small
        return json.dumps(obj, separators=(",", ":"), ensure_ascii=False) + "\n"
    return json.dumps(obj, indent=1, ensure_ascii=False) + "\n"


def build(name: str) -> dict[str, bytes] | str:
    """The files of vector ``name`` ({file name: bytes}), or a reason it cannot be built."""
    desc, factory, stem, kind, opts = VECTORS[name]
    stream = factory()
    if kind == "bt":
        src_name, src = f"{stem}.source.bt", write_bt(stream, config=stream.config)
    else:
        src_name, src = f"{stem}.source.json", _json_text(scene_to_json(stream))
    # encode from the source text, exactly as the test (and a user) will
    s2, cfg, _ = parse_scene(src.encode("utf-8"), "bt" if kind == "bt" else "scene", src_name)
    opts = dict(opts)
    if isinstance(opts.get("pmf_fields"), dict):      # parameters for every predictable field
        opts["pmf_fields"] = _pmf_fields(s2, opts["pmf_fields"])
    try:
        oti, dsi, timescale, aus = encode_scene(s2, cfg, **opts)
    except Exception as e:           # e.g. an encoder option the codec does not offer yet
        return f"{type(e).__name__}: {e}"
    data = write_bifs_file(EncodedStream.of(oti, dsi, aus, timescale))
    decoded = read_bifs_stream(data)
    if opts.get("predictive"):
        # the vector must show what it claims: predictive fields, in the requested intraMode
        pmf = bifs_stats(EncodedStream.of(oti, dsi, aus), compare_plain=False).get("predictive") or {}
        modes = {m for v in pmf.get("fields", {}).values() for m in v["intra_modes"]}
        want = opts.get("pmf_intra_mode")
        if opts.get("pmf_fields"):
            want = opts["pmf_fields"][0][2].get("intra_mode")
        if not modes:
            return "the encoder coded no field predictively"
        if want is not None and str(want) not in modes:
            return f"the encoder used intraMode(s) {sorted(modes)}, not {want}"
    build.options[name] = opts
    return {src_name: src.encode("utf-8"), f"{name}.bifs": data,
            f"{name}.decoded.json": _json_text(scene_to_json(decoded)).encode("utf-8")}


MANIFEST_ABOUT = ("fbacodec test vectors: every release must still decode them. Schema (both "
                  "folders): vectors = [{name, description, source, encoded, decoded, options, "
                  "bytes, sha256, ...}], files relative to this folder; testvectors/README.md.")

build.options = {}       # name -> the encode options as used (pmf_fields expanded)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="compare, write nothing")
    ap.add_argument("names", nargs="*", help="vectors to build (default: all)")
    args = ap.parse_args(argv)
    names = args.names or list(VECTORS)
    manifest_path = OUT / "manifest.json"
    old = json.loads(manifest_path.read_text())["vectors"] if manifest_path.exists() else []
    manifest = {e["name"]: e for e in old}
    bad = 0
    for name in names:
        files = build(name)
        if isinstance(files, str):
            print(f"{name}: SKIPPED ({files})")
            manifest.pop(name, None)
            continue
        bifs = files[f"{name}.bifs"]
        entry = {"name": name, "description": VECTORS[name][0],
                 "source": next(k for k in files if ".source." in k),
                 "encoded": f"{name}.bifs", "decoded": f"{name}.decoded.json",
                 "options": build.options[name], "bytes": len(bifs),
                 "sha256": hashlib.sha256(bifs).hexdigest()}
        if args.check:
            for fname, data in files.items():
                p = OUT / fname
                if not p.exists() or p.read_bytes() != data:
                    print(f"{name}: {fname} differs")
                    bad += 1
            continue
        OUT.mkdir(parents=True, exist_ok=True)
        for fname, data in files.items():
            (OUT / fname).write_bytes(data)
        manifest[name] = entry
        print(f"{name}: {len(bifs)} bytes")
    if not args.check:
        out = {"about": MANIFEST_ABOUT + " Written by scripts/make_bifs_vectors.py.",
               "vectors": [manifest[k] for k in VECTORS if k in manifest]}
        manifest_path.write_text(_json_text(out, compact=False))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
