"""Where the bits of a BIFS stream go: per node type, per field, quantised vs raw, deformation
tables, commands and overhead, per access unit, and what predictive MF fields save.

:func:`bifs_stats` decodes the stream with the codec's statistics collector
(:class:`~fbacodec.bifs.codec.BifsDecoder` with ``collect_stats``), which attributes every bit of
every AU to command overhead, node headers (USE/code/DEF/mask bits), fields (structure and values
of the field, nested nodes excluded) and padding, and records the finer measurements this module
uses: the bit span of every node (for whole deformation-table subtrees), the predictively coded
fields and the quantised/raw value bits of each field (:class:`~fbacodec.bifs.codec.BifsStats`).

The result (plain JSON types) has ``total_bits`` = 8 x the file size, and groups that each sum to
it exactly (checked here, :func:`check_groups`):

* ``by_part``: container (file header, config, index), commands, node_headers, fields, padding;
* ``by_node_type``: each node type's header bits plus its fields' bits, then ``(commands)``,
  ``(padding)``, ``(container)``;
* ``by_field``: ``Type.field`` bits, then ``(node headers)``, ``(commands)``, ``(padding)``,
  ``(container)``;
* ``by_coding``: quantised (SF values coded with a quantiser), raw (SF values coded plainly:
  float32, int32, strings, ...), predictive (predictive MF fields, their headers included),
  structure (everything else inside AUs: commands, node headers, masks, MF headers), padding,
  container;
* ``by_table``: deformation_tables (FaceDefTables, FaceDefMesh, FaceDefTransform, BodyDefTable
  subtrees and the FDP.faceDefTables / BDP.bodyDefTables lists holding them), other (the rest of
  the AUs), container;
* ``by_au``: ``AU <k> @<time>`` bits, then ``(container)``.

``access_units`` lists, per AU, its time, bits, commands and a few parts; ``predictive`` (only
when the config says usePredictiveMFField) gives the predictively coded fields and, from a
re-encoding of the decoded scene with predictive coding off, what they would cost plainly and
what predictive coding saves.
"""

from __future__ import annotations

import copy
from typing import Any

from ..bifs.codec import BifsDecoder, BifsStats, encode_stream
from ..containers.stream import EncodedStream
from ..bifs.config import decode_bifs_config
from .model import BifsStream
from ..errors import FbaCodecError

__all__ = ["bifs_stats", "stats_from_collector", "format_bifs_stats", "check_groups",
           "DEFORMATION_NODES"]

DEFORMATION_NODES = frozenset(("FaceDefTables", "FaceDefMesh", "FaceDefTransform",
                               "BodyDefTable"))
DEFORMATION_LISTS = (("FDP", "faceDefTables"), ("BDP", "bodyDefTables"))
GROUPS = ("by_part", "by_node_type", "by_field", "by_coding", "by_table", "by_au")


def _union_bits(spans: list[tuple[int, int]]) -> int:
    total, end = 0, -1
    for a, b in sorted(spans):
        if a >= end:
            total += b - a
            end = b
        elif b > end:
            total += b - end
            end = b
    return total


def _snapshot(st) -> dict:
    return {"total": st.total_bits, "padding": st.padding_bits,
            "commands": sum(st.commands.values()), "nodes": sum(st.nodes.values()),
            "fields": sum(st.fields.values())}


def _command_name(cmd) -> str:
    return type(cmd).__name__


def bifs_stats(encoded: EncodedStream, *, file_bits: int | None = None,
               compare_plain: bool = True, gpac_compat: bool = False) -> dict:
    """Statistics of a BIFS stream (an :class:`~fbacodec.containers.stream.EncodedStream`).

    ``file_bits``: the size of the file the stream came from, in bits (default: the AUs plus the
    config); the difference to the AUs is the container overhead.  ``compare_plain``: for a
    stream with predictive MF fields, re-encode the decoded scene without them to measure what
    they save.  Bad streams raise the decoder's typed errors.
    """
    dsi, oti, timescale = encoded.dsi, encoded.oti, encoded.timescale
    aus = encoded.samples
    cfg = decode_bifs_config(bytes(dsi), oti)
    dec = BifsDecoder(cfg, gpac_compat=gpac_compat, collect_stats=True)
    stream = BifsStream(cfg, timescale=timescale)
    records = []
    deform_bits = 0
    for k, (t, data, is_rap) in enumerate(aus):
        before = _snapshot(dec.stats)
        first_span = len(dec.stats.node_spans)
        au = dec.decode_au(data, t)
        au.is_rap = bool(is_rap)
        stream.access_units.append(au)
        after = _snapshot(dec.stats)
        d = {key: after[key] - before[key] for key in after}
        au_deform = _union_bits([(a, b) for _k, typ, a, b in dec.stats.node_spans[first_span:]
                                 if typ in DEFORMATION_NODES])
        del dec.stats.node_spans[first_span:]          # only this AU's spans are needed
        deform_bits += au_deform
        records.append({"index": k, "time": t, "bytes": len(data), "bits": d["total"],
                        "commands": [_command_name(c) for c in au.commands],
                        "command_bits": d["commands"], "node_header_bits": d["nodes"],
                        "field_bits": d["fields"], "padding_bits": d["padding"],
                        "deformation_table_bits": au_deform})
    st = dec.stats
    au_bits = st.total_bits
    if file_bits is None:
        file_bits = au_bits + 8 * len(dsi)
    if file_bits < au_bits:
        raise ValueError("file_bits smaller than the access units it holds")
    # the lists holding the tables are deformation-table overhead too (not inside the spans)
    deform_bits += sum(st.fields.get(k, 0) for k in DEFORMATION_LISTS)

    predictive = None
    pmf_bits = sum(d["bits"] for d in st.predictive_fields.values())
    if cfg.use_predictive_mf_field:
        predictive = _predictive_report(stream, dec, au_bits, compare_plain, gpac_compat)

    config_info = {"oti": oti, "version": cfg.version, "node_id_bits": cfg.node_id_bits,
                   "route_id_bits": cfg.route_id_bits, "proto_id_bits": cfg.proto_id_bits,
                   "use_predictive_mf_field": cfg.use_predictive_mf_field,
                   "is_command_stream": cfg.is_command_stream, "dsi_hex": bytes(dsi).hex()}
    return stats_from_collector(st, file_bits=file_bits, au_records=records,
                                deformation_bits=deform_bits, predictive_bits=pmf_bits,
                                predictive_quantised_bits=st.predictive_quantised_bits,
                                field_coding=st.field_coding, config=config_info,
                                predictive=predictive)


def _predictive_report(stream: BifsStream, dec: BifsDecoder, au_bits: int,
                       compare_plain: bool, gpac_compat: bool) -> dict:
    fields = {f"{t}.{f}": dict(v) for (t, f), v in sorted(dec.stats.predictive_fields.items())}
    out: dict[str, Any] = {"fields": fields,
                           "bits": sum(v["bits"] for v in fields.values()),
                           "stream_bits": au_bits}
    if not compare_plain:
        return out
    try:
        pst = BifsStats()
        plain = copy.deepcopy(stream)
        plain_aus = encode_stream(plain, predictive=False, gpac_compat=gpac_compat,
                                  stats=pst).payloads
    except FbaCodecError as e:
        out["plain_error"] = str(e)
        return out
    plain_bits = 8 * sum(len(a) for a in plain_aus)
    for key, v in fields.items():
        t, f = key.split(".", 1)
        # what this stream spends on every instance of the field vs the plain re-encoding
        here = dec.stats.fields.get((t, f), 0)
        there = pst.fields.get((t, f), 0) if pst is not None else None
        v["field_bits"] = here
        v["plain_field_bits"] = there
        v["saved_bits"] = None if there is None else there - here
    out["plain_stream_bits"] = plain_bits
    out["saved_bits"] = plain_bits - au_bits
    out["saved_percent"] = round(100.0 * (plain_bits - au_bits) / plain_bits, 2) if plain_bits else 0.0
    return out


def stats_from_collector(st, *, file_bits: int, au_records: list[dict] | None = None,
                         deformation_bits: int = 0, predictive_bits: int = 0,
                         predictive_quantised_bits: int = 0,
                         field_coding: dict | None = None, config: dict | None = None,
                         predictive: dict | None = None) -> dict:
    """Build the statistics dict from a collector ``st`` (attributes ``total_bits``,
    ``padding_bits``, ``access_units``, ``commands``, ``nodes``, ``node_counts``, ``fields``,
    ``quantised_bits``, ``raw_bits``, as :class:`~fbacodec.bifs.codec.BifsStats`)."""
    au_bits = st.total_bits
    container = file_bits - au_bits
    commands = sum(st.commands.values())
    headers = sum(st.nodes.values())
    field_bits = sum(st.fields.values())
    if commands + headers + field_bits + st.padding_bits != au_bits:
        raise ValueError("the collector's parts do not add up to its total")
    by_part = {"container": container, "commands": commands, "node_headers": headers,
               "fields": field_bits, "padding": st.padding_bits}

    per_type: dict[str, int] = {}
    for t, b in st.nodes.items():
        per_type[t] = per_type.get(t, 0) + b
    for (t, _f), b in st.fields.items():
        per_type[t] = per_type.get(t, 0) + b
    by_node_type = dict(sorted(per_type.items(), key=lambda kv: (-kv[1], kv[0])))
    by_node_type.update({"(commands)": commands, "(padding)": st.padding_bits,
                         "(container)": container})

    by_field = {f"{t}.{f}": b for (t, f), b in sorted(st.fields.items(),
                                                      key=lambda kv: (-kv[1], kv[0]))}
    by_field.update({"(node headers)": headers, "(commands)": commands,
                     "(padding)": st.padding_bits, "(container)": container})

    quantised = st.quantised_bits - predictive_quantised_bits
    structure = au_bits - st.padding_bits - quantised - st.raw_bits - predictive_bits
    by_coding = {"quantised": quantised, "raw": st.raw_bits, "predictive": predictive_bits,
                 "structure": structure, "padding": st.padding_bits, "container": container}

    by_table = {"deformation_tables": deformation_bits, "other": au_bits - deformation_bits,
                "container": container}

    records = au_records or []
    by_au = {f"AU {r['index']} @{r['time']}": r["bits"] for r in records}
    if records and sum(by_au.values()) != au_bits:
        raise ValueError("the access-unit records do not add up to the collector's total")
    if not records:
        by_au["(access units)"] = au_bits
    by_au["(container)"] = container

    fields_detail = {}
    for (t, f), b in sorted(st.fields.items(), key=lambda kv: (-kv[1], kv[0])):
        q, r = (field_coding or {}).get((t, f), (None, None))
        fields_detail[f"{t}.{f}"] = {"bits": b, "quantised_bits": q, "raw_bits": r}

    out = {"format": "fbacodec-bifs-stats", "total_bits": file_bits, "bytes": file_bits // 8,
           "access_unit_bits": au_bits, "container_bits": container,
           "access_units_count": len(records) if records else st.access_units,
           "config": config or {},
           "deformation_table_share": round(deformation_bits / file_bits, 4) if file_bits else 0.0,
           "node_counts": dict(sorted(st.node_counts.items(), key=lambda kv: (-kv[1], kv[0]))),
           "by_part": by_part, "by_node_type": by_node_type, "by_field": by_field,
           "by_coding": by_coding, "by_table": by_table, "by_au": by_au,
           "fields": fields_detail, "access_units": records}
    if predictive is not None:
        out["predictive"] = predictive
    check_groups(out)
    return out


def check_groups(st: dict) -> None:
    """Raise ValueError unless every group of ``st`` sums to ``total_bits`` (no negative part)."""
    for g in GROUPS:
        values = st[g].values()
        if sum(values) != st["total_bits"]:
            raise ValueError(f"stats group {g} sums to {sum(values)}, not {st['total_bits']}")
        if any(v < 0 for v in values):
            raise ValueError(f"stats group {g} has a negative part")


# --- text -------------------------------------------------------------------------------------

def _pct(b: int, total: int) -> str:
    return f"{100.0 * b / total:5.1f}%" if total else "   - "


def _table(title: str, rows: list[tuple[str, int]], total: int, extra: dict | None = None,
           limit: int | None = None) -> list[str]:
    shown = rows if limit is None else rows[:limit]
    width = max([len(title)] + [len(k) for k, _ in shown]) + 2
    lines = [f"{title:<{width}}{'bits':>12} {'bytes':>10}  share" + ("   count" if extra else "")]
    for k, b in shown:
        cnt = f"  {extra[k]:>6}" if extra and k in extra else ""
        lines.append(f"  {k:<{width - 2}}{b:>12,} {b / 8:>10,.0f} {_pct(b, total)}{cnt}")
    rest = rows[len(shown):]
    if rest:
        b = sum(v for _, v in rest)
        lines.append(f"  {'(' + str(len(rest)) + ' more)':<{width - 2}}{b:>12,} {b / 8:>10,.0f} "
                     f"{_pct(b, total)}")
    return lines


def format_bifs_stats(st: dict, name: str = "stream") -> str:
    """A text report of :func:`bifs_stats` output (a few small tables)."""
    total = st["total_bits"]
    cfg = st.get("config", {})
    head = (f"{name}: {st['bytes']:,} bytes ({total:,} bits), "
            f"{st['access_units_count']} access unit{'s' if st['access_units_count'] != 1 else ''}")
    if cfg:
        head += (f", BIFSConfig v{cfg.get('version')} (OTI {cfg.get('oti')}), nodeIDbits "
                 f"{cfg.get('node_id_bits')}"
                 + (", predictive MF fields" if cfg.get("use_predictive_mf_field") else ""))
    lines = [head, ""]
    lines += _table("part", list(st["by_part"].items()), total)
    lines.append("")
    lines += _table("coding", list(st["by_coding"].items()), total)
    lines.append("")
    dt = st["by_table"]["deformation_tables"]
    lines.append(f"deformation tables (FaceDefTables/FaceDefMesh/FaceDefTransform/BodyDefTable): "
                 f"{dt:,} bits ({_pct(dt, total).strip()})")
    lines.append("")
    types = [(k, v) for k, v in st["by_node_type"].items() if not k.startswith("(")]
    lines += _table("node type", types, total, st.get("node_counts"), limit=15)
    lines.append("")
    fields = [(k, v) for k, v in st["by_field"].items() if not k.startswith("(")]
    lines += _table("field", fields, total, limit=20)
    aus = st.get("access_units") or []
    if aus:
        lines.append("")
        lines.append(f"{'access unit':<14}{'time':>10}{'bits':>12}  commands")
        for r in aus[:20]:
            names = r.get("commands", [])
            cmds = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
            lines.append(f"  {r['index']:<12}{r['time']:>10}{r['bits']:>12,}  {cmds}")
        if len(aus) > 20:
            lines.append(f"  ({len(aus) - 20} more)")
    p = st.get("predictive")
    if p is not None:
        lines.append("")
        lines.append(f"predictive MF fields: {p['bits']:,} bits in {len(p['fields'])} field "
                     f"type(s)")
        for k, v in p["fields"].items():
            saved = v.get("saved_bits")
            lines.append(f"  {k}: {v['fields']} predictive field(s), {v['values']:,} values, "
                         f"{v['bits']:,} bits" + (
                             f"; every {k} here {v['field_bits']:,} bits, coded plainly "
                             f"{v['plain_field_bits']:,}: saves {saved:,}"
                             if saved is not None else ""))
        if "saved_bits" in p:
            lines.append(f"  whole stream without predictive coding: {p['plain_stream_bits']:,} "
                         f"bits; predictive coding saves {p['saved_bits']:,} bits "
                         f"({p['saved_percent']}%)")
        elif "plain_error" in p:
            lines.append(f"  (no plain re-encoding: {p['plain_error']})")
    return "\n".join(lines) + "\n"
