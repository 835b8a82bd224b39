#!/usr/bin/env python3
"""Benchmark the BIFS scene codec on a synthetic face model (issue 3, "What it must show").

The scene is ``fbacodec.models.synthetic_face(N)`` (default N = 10,000 mesh vertices, 84 feature
points, deformation tables for all 66 low-level FAPs), coded three ways:

* BIFS without quantisation;
* BIFS with a QuantizationParameter (position3D 14 bits over the bounds, texture coordinates
  12 bits, normalQuant FALSE) scoped to faceSceneGraph;
* the same with predictive MF fields (BIFSv2Config usePredictiveMFField; the mesh Coordinates
  DEF'd in carriers and USE'd, ``pmf_layout``, so the points can be coded predictively too).

Encode and decode times (CPU seconds: the machine is shared) are the best of ``--repeat`` runs
of ``encode_stream`` / ``decode_stream`` (the whole access unit, config included), sizes are
``.bifs`` files.  For comparison, the same scene's numbers as raw arrays (float32 for every
float component, int32 for every integer, UTF-8 for strings, one byte per bool: the sum of the
array bytes), and the BT text, each plain, under gzip -9 and under xz -9e (Python's zlib/lzma
with the same settings: deflate level 9, LZMA2 preset 9 | EXTREME).

    python scripts/bench_bifs.py              # table
    python scripts/bench_bifs.py --json       # machine-readable
    python scripts/bench_bifs.py -n 2000      # a smaller face
    python scripts/bench_bifs.py --cli        # the CLI timings only (issue 10, item 4)

``--cli`` times the commands themselves (issue 10's targets): the face written as BT (plain,
quantised, quantised with the predictive layout) and ``fbacodec encode face.bt -o face.bifs``
(``--predictive`` for the third), ``fbacodec decode face.bifs -o face.bt`` and ``-o face.json``,
each the best of ``--repeat`` runs in CPU seconds (the machine is shared).  Each child runs
the same command on a tiny scene (one Shape) first: the fixed cost (interpreter start-up,
imports, option parsing, first-use set-up), printed apart (whole-process CPU of the tiny
command alone, from ``os.wait4``); the face's figure is the CPU time of the second command in
that child, and its memory the growth of the child's peak RSS over the baseline the first one
left (``VmHWM`` of ``/proc/self/status``).  Every output is checked: the .bifs decodes to BT equal
to what ``encode_stream`` / ``write_bt`` give in-process.
"""

from __future__ import annotations

import argparse
import gzip
import json
import lzma
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fbacodec.containers.stream import EncodedStream
from fbacodec.bifs import nodetables as nt  # noqa: E402
from fbacodec.scene.btdump import write_bt  # noqa: E402
from fbacodec.bifs.codec import decode_stream, encode_stream  # noqa: E402
from fbacodec.containers.bifsfile import write_bifs_file  # noqa: E402
from fbacodec.scene.model import Node  # noqa: E402
from fbacodec.models import synthetic_face  # noqa: E402
from fbacodec.scene.stats import bifs_stats  # noqa: E402
from benchutil import best_child  # noqa: E402  (scripts/ is on sys.path when run)

TARGET_S = 2.0


def raw_arrays(stream) -> dict[str, bytes]:
    """The scene's values as raw arrays, one per (node type, field): float32 / int32 / UTF-8 /
    one byte per bool, in scene order (each DEF'd node once)."""
    parts: dict[str, list] = {}
    seen: set[int] = set()

    def add(key, arr: bytes):
        parts.setdefault(key, []).append(arr)

    def walk(node: Node):
        if id(node) in seen:
            return
        seen.add(id(node))
        nd = nt.node_def(node.type)
        for name, value in node.fields.items():
            f = nd.field(name)
            key = f"{node.type}.{name}"
            sf = f.sftype
            values = value if f.is_mf else [value]
            if sf == "SFNode":
                for v in values:
                    if v is not None:
                        walk(v)
            elif sf in ("SFInt32",):
                add(key, np.asarray(values, dtype=">i4").tobytes())
            elif sf == "SFBool":
                add(key, bytes(int(bool(v)) for v in values))
            elif sf in ("SFString", "SFURL"):
                add(key, b"".join(str(v).encode("utf-8") for v in values))
            elif sf == "SFTime":
                add(key, np.asarray(values, dtype=">f8").tobytes())
            else:
                add(key, np.asarray(values, dtype=">f4").tobytes())

    for au in stream.access_units:
        for cmd in au.commands:
            root = getattr(cmd, "root", None)
            if root is not None:
                walk(root)
    return {k: b"".join(v) for k, v in parts.items()}


def _best(fn, repeat: int):
    best, out = None, None
    for _ in range(repeat):
        t = time.process_time()
        out = fn()
        dt = time.process_time() - t
        best = dt if best is None else min(best, dt)
    return best, out


def bench_variant(name: str, stream, repeat: int, **opts) -> dict:
    enc_s, es = _best(lambda: encode_stream(stream, **opts), repeat)
    dec_s, _ = _best(lambda: decode_stream(es), repeat)
    data = write_bifs_file(es)
    return {"variant": name, "bytes": len(data), "encode_s": round(enc_s, 4),
            "decode_s": round(dec_s, 4), "oti": es.oti,
            "gzip9_bytes": len(gzip.compress(data, 9)),
            "xz9e_bytes": len(lzma.compress(data, preset=9 | lzma.PRESET_EXTREME))}


def _scene_facts(stream) -> dict:
    root = stream.access_units[0].commands[0].root
    face = root.fields["children"][0]
    fdp = face.fields["fdp"]
    graph = [n for n in fdp.fields["faceSceneGraph"] if n.type == "Transform"][0]
    ifs = [c for c in graph.fields["children"]
           if c.type == "Shape" and "coordIndex" in c.fields["geometry"].fields][0]
    geo = ifs.fields["geometry"]
    meshes = fdp.fields.get("faceDefTables", [])
    entries = sum(len(m.fields["coordIndex"]) for t in meshes for m in t.fields.get("faceDefMesh", []))
    disp = sum(len(m.fields["displacements"]) for t in meshes
               for m in t.fields.get("faceDefMesh", []))
    return {"mesh_vertices": len(geo.fields["coord"].fields["point"]),
            "triangles": len(geo.fields["coordIndex"]) // 4,
            "feature_points": len(fdp.fields["featurePointsCoord"].fields["point"]),
            "face_def_tables": len(meshes), "face_def_mesh_vertex_entries": entries,
            "face_def_mesh_displacements": disp}


SUITE_SCENE = "bifs-2D-positioning-clipper2D"     # 19 node types, 2D and 3D, ROUTEs


def bench_suite_scene(repeat: int, name: str = SUITE_SCENE) -> dict | None:
    """A GPAC suite scene with many node types (issue 9): its .bt encoded and its AUs decoded,
    best of ``repeat``; None without ../shared."""
    suite = ROOT.parent / "shared" / "vectors" / "gpac-suite"
    path = suite / f"{name}.bt"
    if not path.is_file():
        return None
    import warnings
    from fbacodec.bifs.config import iter_scene_nodes
    from fbacodec.scene.bt import read_bt
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = read_bt(path.read_text("utf-8"), str(path))
        enc_s, es = _best(lambda: encode_stream(doc.stream), repeat)
        dec_s, dec = _best(lambda: decode_stream(es), repeat)
    nodes = [n for au in dec.access_units for c in au.commands
             for n in iter_scene_nodes(getattr(c, "root", None))]
    return {"scene": name, "nodes": len(nodes), "node_types": len({n.type for n in nodes}),
            "bytes": sum(len(x.data) for x in es.samples), "encode_s": round(enc_s, 4),
            "decode_s": round(dec_s, 4)}


def generality(face, face_row: dict, suite: dict | None, repeat: int) -> dict:
    """issue 9: what the per-node generality (node tables, field-by-field defaults, DEF/USE,
    PROTO and Script checks, ...) costs on the face.  The suite scene's nodes carry almost no
    values, so its time per node is that cost; times the face's node count, as a share of the
    face's encode/decode time (unquantised).  Also the same face structure with 10 vertices
    (synthetic_face(10): the same 167 nodes, few values) for comparison: an upper bound, as
    its small MF fields still code their values one at a time."""
    from fbacodec.bifs.config import iter_scene_nodes
    nodes = sum(1 for au in face.access_units for c in au.commands
                for _ in iter_scene_nodes(getattr(c, "root", None)))
    small = synthetic_face(10)
    enc_s, es = _best(lambda: encode_stream(small), repeat)
    dec_s, _ = _best(lambda: decode_stream(es), repeat)
    out = {"face_nodes": nodes, "face_encode_s": face_row["encode_s"],
           "face_decode_s": face_row["decode_s"], "face10_encode_s": round(enc_s, 4),
           "face10_decode_s": round(dec_s, 4),
           "face10_share_encode": round(enc_s / face_row["encode_s"], 3),
           "face10_share_decode": round(dec_s / face_row["decode_s"], 3)}
    if suite:
        for k in ("encode", "decode"):
            per = suite[f"{k}_s"] / suite["nodes"]
            out[f"suite_{k}_us_per_node"] = round(1e6 * per, 1)
            out[f"share_{k}"] = round(per * nodes / face_row[f"{k}_s"], 3)
    return out


def run(n: int, repeat: int) -> dict:
    plain = synthetic_face(n)
    quant = synthetic_face(n, quantised=True)
    quant_pmf = synthetic_face(n, quantised=True, pmf_layout=True)
    rows = [bench_variant("BIFS, no quantisation", plain, repeat),
            bench_variant("BIFS, quantised", quant, repeat),
            bench_variant("BIFS, quantised + predictive", quant_pmf, repeat, predictive=True)]
    # where the bits go, and what predictive coding saves per field (fbacodec stats)
    _es = encode_stream(quant_pmf, predictive=True)
    dsi, oti, aus = _es.dsi, _es.oti, _es.payloads
    st = bifs_stats(EncodedStream.of(oti, dsi, [(0, aus[0], True)]))
    pmf = st["predictive"]
    savings = {k: {"predictive_fields": v["fields"], "values": v["values"],
                   "bits": v["field_bits"], "plain_bits": v["plain_field_bits"],
                   "saved_bits": v["saved_bits"]} for k, v in pmf["fields"].items()}
    shares = {"deformation_tables": st["by_table"]["deformation_tables"] / st["total_bits"],
              **{k: v / st["total_bits"] for k, v in st["by_coding"].items()}}
    arrays = raw_arrays(plain)
    blob = b"".join(arrays.values())
    bt = write_bt(plain, config=plain.config).encode("utf-8")
    refs = {
        "raw float32/int32 arrays": len(blob),
        "raw arrays, gzip -9": len(gzip.compress(blob, 9)),
        "raw arrays, xz -9e": len(lzma.compress(blob, preset=9 | lzma.PRESET_EXTREME)),
        "BT text": len(bt),
        "BT text, gzip -9": len(gzip.compress(bt, 9)),
        "BT text, xz -9e": len(lzma.compress(bt, preset=9 | lzma.PRESET_EXTREME)),
    }
    worst_enc = max(r["encode_s"] for r in rows)
    worst_dec = max(r["decode_s"] for r in rows)
    suite = bench_suite_scene(repeat)
    return {"scene": f"synthetic_face({n})", "facts": _scene_facts(plain), "repeat": repeat,
            "suite_scene": suite, "generality": generality(plain, rows[0], suite, repeat),
            "bifs": rows, "references": refs, "predictive_savings": savings,
            "predictive_saved_bits": pmf.get("saved_bits"),
            "quantised_predictive_shares": {k: round(v, 4) for k, v in shares.items()},
            "largest_arrays": dict(sorted(((k, len(v)) for k, v in arrays.items()),
                                          key=lambda kv: -kv[1])[:6]),
            "target_s": TARGET_S, "encode_target_met": worst_enc < TARGET_S,
            "decode_target_met": worst_dec < TARGET_S}


#: issue 10's targets for synthetic_face(10000) through the CLI, fixed cost excluded (seconds)
CLI_TARGETS = {"encode": 0.39, "decode_bt": 0.23}
CLI_RSS_TARGET_MB = 40.0

TINY_BT = """InitialObjectDescriptor {
 objectDescriptorID 1
 esDescr [ ES_Descriptor { ES_ID 1 decConfigDescr DecoderConfigDescriptor {
  streamType 3 decSpecificInfo BIFSConfig { isCommandStream true pixelMetric false } } } ]
}
Group { children [ Shape { geometry Box { size 1 2 3 } } ] }
"""


def bench_cli(n: int, repeat: int) -> dict:
    """issue 10 item 4: the CLI on synthetic_face(n), BT -> .bifs, .bifs -> BT and scene JSON."""
    from fbacodec.scene.files import load_scene, scene_output_files
    variants = [("unquantised", {}, []), ("quantised", {"quantised": True}, []),
                ("predictive", {"quantised": True, "pmf_layout": True}, ["--predictive"])]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        tiny_bt = tmp / "tiny.bt"
        tiny_bt.write_text(TINY_BT)
        tiny = {"encode": ["encode", str(tiny_bt), "-o", str(tmp / "tiny.bifs")],
                "decode_bt": ["decode", str(tmp / "tiny.bifs"), "-o", str(tmp / "tiny_out.bt")],
                "decode_json": ["decode", str(tmp / "tiny.bifs"), "-o",
                                str(tmp / "tiny_out.json")]}
        fixed = {"version": best_child([], ["--version"], repeat)}
        for key, args in tiny.items():
            fixed[key] = best_child([], args, repeat)
        for name, kw, opts in variants:
            stream = synthetic_face(n, **kw)
            bt_text = write_bt(stream, config=stream.config)
            bt = tmp / f"{name}.bt"
            bt.write_text(bt_text)
            bifs, out_bt, out_json = (tmp / f"{name}.bifs", tmp / f"{name}_out.bt",
                                      tmp / f"{name}_out.json")
            row = {"variant": name, "bt_bytes": len(bt_text.encode())}
            for key, args in (("encode", ["encode", str(bt), "-o", str(bifs)] + opts),
                              ("decode_bt", ["decode", str(bifs), "-o", str(out_bt)]),
                              ("decode_json", ["decode", str(bifs), "-o", str(out_json)])):
                r = best_child(tiny[key] + (opts if key == "encode" else []), args, repeat)
                row[key + "_s"] = round(r["run_s"], 4)
                row[key + "_rss_mb"] = round(r["peak_mb"], 1)
            # the CLI wrote what the in-process scene files API gives
            sc = load_scene(bt)
            (_, data), = scene_output_files(sc.stream, sc.config, str(bifs),
                                            predictive=bool(opts))
            assert bifs.read_bytes() == data, name
            sc = load_scene(bifs)
            (_, data), = scene_output_files(sc.stream, sc.config, str(out_bt),
                                            names=sc.meta.get("names"))
            assert out_bt.read_bytes() == data, name
            row["bifs_bytes"] = bifs.stat().st_size
            rows.append(row)
    return {"n": n, "repeat": repeat,
            "fixed": {k: {"cpu_s": round(v["process_s"], 3), "imports_s": round(v["fixed_s"], 3)
                          if k == "version" else round(v["fixed_s"] + v["run_s"], 3),
                          "rss_mb": round(v["base_mb"] + v["peak_mb"], 1)}
                      for k, v in fixed.items()},
            "rows": rows, "targets": CLI_TARGETS, "rss_target_mb": CLI_RSS_TARGET_MB}


def format_cli(res: dict) -> str:
    fx = res["fixed"]
    lines = [f"CLI on synthetic_face({res['n']}): CPU seconds (user + system of the child), "
             f"best of {res['repeat']}, in the child after the same command on a tiny scene "
             "(start-up, imports, first use: the fixed cost); MB = peak RSS above that baseline",
             "fixed cost (whole process, tiny scene; --version): " + ", ".join(
                 f"{k} {v['cpu_s']:.3f} s / {v['rss_mb']:.0f} MB" for k, v in fx.items()),
             "",
             f"{'variant':<13}{'BT bytes':>11}{'.bifs':>10}{'BT->bifs s':>12}{'MB':>6}"
             f"{'bifs->BT s':>12}{'MB':>6}{'bifs->json s':>14}{'MB':>6}"]
    for r in res["rows"]:
        lines.append(f"{r['variant']:<13}{r['bt_bytes']:>11,}{r['bifs_bytes']:>10,}"
                     f"{r['encode_s']:>12.3f}{r['encode_rss_mb']:>6.0f}"
                     f"{r['decode_bt_s']:>12.3f}{r['decode_bt_rss_mb']:>6.0f}"
                     f"{r['decode_json_s']:>14.3f}{r['decode_json_rss_mb']:>6.0f}")
    t = res["targets"]
    for key, label in (("encode", "BT -> .bifs"), ("decode_bt", ".bifs -> BT")):
        got = {r["variant"]: r[key + "_s"] for r in res["rows"]}
        ok = all(v < t[key] for k, v in got.items() if k != "predictive")
        lines.append(f"target {label} < {t[key]} s (unquantised, quantised): "
                     f"{'met' if ok else 'NOT met'}")
    # the memory target goes with its two commands; scene JSON out is reported beside it
    worst = max(r[k] for r in res["rows"] for k in ("encode_rss_mb", "decode_bt_rss_mb"))
    lines.append(f"target peak memory <= {res['rss_target_mb']:.0f} MB above the baseline "
                 f"(BT -> .bifs, .bifs -> BT): "
                 f"{'met' if worst <= res['rss_target_mb'] else 'NOT met'} ({worst:.0f} MB)")
    worst_json = max(r["decode_json_rss_mb"] for r in res["rows"])
    lines.append(f"(.bifs -> scene JSON: at most {worst_json:.0f} MB above the baseline; the "
                 f"JSON text is built whole before it is written)")
    return "\n".join(lines) + "\n"


def format_table(res: dict) -> str:
    f = res["facts"]
    raw = res["references"]["raw float32/int32 arrays"]
    lines = [f"{res['scene']}: {f['mesh_vertices']:,} mesh vertices, {f['triangles']:,} "
             f"triangles, {f['feature_points']} feature points, {f['face_def_tables']} "
             f"FaceDefTables ({f['face_def_mesh_vertex_entries']:,} vertex entries, "
             f"{f['face_def_mesh_displacements']:,} displacements); best of {res['repeat']}",
             "",
             f"{'coding':<34}{'bytes':>11}{'vs raw':>8}{'encode s':>10}{'decode s':>10}"
             f"{'gzip -9':>10}{'xz -9e':>10}"]
    for r in res["bifs"]:
        lines.append(f"{r['variant']:<34}{r['bytes']:>11,}{r['bytes'] / raw:>8.2f}"
                     f"{r['encode_s']:>10.3f}{r['decode_s']:>10.3f}{r['gzip9_bytes']:>10,}"
                     f"{r['xz9e_bytes']:>10,}")
    for k, v in res["references"].items():
        lines.append(f"{k:<34}{v:>11,}{v / raw:>8.2f}")
    lines.append("")
    sh = res["quantised_predictive_shares"]
    lines.append(f"quantised + predictive, share of the bits: deformation tables "
                 f"{100 * sh['deformation_tables']:.1f}%, quantised values "
                 f"{100 * sh['quantised']:.1f}%, raw values {100 * sh['raw']:.1f}%, predictive "
                 f"fields {100 * sh['predictive']:.1f}%, structure {100 * sh['structure']:.1f}%")
    lines.append(f"predictive coding saves {res['predictive_saved_bits'] // 8:,} bytes:")
    for k, v in res["predictive_savings"].items():
        lines.append(f"  {k:<28} {v['predictive_fields']} predictive field(s), "
                     f"{v['plain_bits'] // 8:>9,} -> {v['bits'] // 8:>9,} bytes")
    lines.append("largest raw arrays: " + ", ".join(f"{k} {v:,}" for k, v in
                                                    res["largest_arrays"].items()))
    ss = res.get("suite_scene")
    if ss:
        lines.append(f"GPAC suite scene {ss['scene']}: {ss['nodes']} nodes of "
                     f"{ss['node_types']} types, {ss['bytes']:,} bytes; encode "
                     f"{1000 * ss['encode_s']:.1f} ms, decode {1000 * ss['decode_s']:.1f} ms")
    g = res["generality"]
    if "share_encode" in g:
        lines.append(f"per-node generality on the face ({g['face_nodes']} nodes): the suite "
                     f"scene's {g['suite_encode_us_per_node']:.0f} / "
                     f"{g['suite_decode_us_per_node']:.0f} us per node (encode / decode) = "
                     f"{100 * g['share_encode']:.1f} % / {100 * g['share_decode']:.1f} % of the "
                     f"face's time (target <= 10 %)")
    lines.append(f"the face's structure with 10 vertices (synthetic_face(10)): encode "
                 f"{1000 * g['face10_encode_s']:.1f} ms, decode {1000 * g['face10_decode_s']:.1f} "
                 f"ms = {100 * g['face10_share_encode']:.0f} % / "
                 f"{100 * g['face10_share_decode']:.0f} % of the face's")
    ok = res["encode_target_met"] and res["decode_target_met"]
    lines.append(f"target: encode and decode each under {res['target_s']:g} s: "
                 f"{'met' if ok else 'NOT met'}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", "--vertices", type=int, default=10000, help="face mesh vertices")
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing (best is kept)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    ap.add_argument("--cli", action="store_true",
                    help="time the CLI commands instead (issue 10's targets)")
    args = ap.parse_args(argv)
    if args.cli:
        res = bench_cli(args.vertices, max(1, args.repeat))
        print(json.dumps(res, indent=1) if args.json else format_cli(res), end="")
        return 0
    res = run(args.vertices, max(1, args.repeat))
    print(json.dumps(res, indent=1) if args.json else format_table(res), end="" if not args.json
          else "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
