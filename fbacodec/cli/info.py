"""``fbacodec info FILE``: what a file is and what it holds, told from its content.

The kind comes from the registry's content scores (:func:`fbacodec.io.sniff`), never from the
extension: a ``.bin`` FBA stream or a renamed MP4 is reported as what it is.  Per kind:

* animation (.fap, .bap, frames JSON): tracks, frames, frame rate, duration, parameters used;
* FBA stream: the same, plus planes, intra planes, quantisers, bytes and bit-rate;
* BIFS stream (.bifs, NHNT index): config, access units, timescale, duration, node types;
* scene (.bt, scene JSON): config (None when the file gives none), access units, node types;
* MP4: brands, the iods, every track (handler, stream type, OTI, samples, sync samples,
  timescale, duration, decoder config), the scene's node types and every animation track's
  nodes, frames, frame rate, duration and quantisers.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import click

from ..errors import FbaCodecError
from ..fileio import read_input_bytes
from .common import CONTEXT, echo_json, reporting

__all__ = ["info", "describe"]


class InfoError(FbaCodecError):
    pass


def _config(cfg) -> dict | None:
    if cfg is None:
        return None
    d = {"version": cfg.version, "nodeIDbits": cfg.node_id_bits, "routeIDbits": cfg.route_id_bits,
         "isCommandStream": cfg.is_command_stream}
    if cfg.version == 2:
        d.update(protoIDbits=cfg.proto_id_bits, usePredictiveMFField=cfg.use_predictive_mf_field)
    if cfg.is_command_stream:
        d.update(pixelMetric=cfg.pixel_metric, pixelWidth=cfg.pixel_width,
                 pixelHeight=cfg.pixel_height)
    else:
        d.update(randomAccess=cfg.random_access, animatedNodes=list(cfg.anim_node_ids))
    return d


def _track_info(t, fps_hint=None) -> dict:
    if t is None:
        return {}
    fr = float(t.frame_rate)
    return {"frames": int(t.nframes), "frame_rate": fr,
            "duration_s": round(t.nframes / fr, 6) if fr else None,
            "first_frame": int(t.frame_numbers[0]) if t.nframes else None,
            "parameters_used": int(t.mask.any(axis=0).sum())}


def _animation(anim) -> dict:
    out = {}
    if anim.face is not None:
        out["face"] = _track_info(anim.face)
    if anim.body is not None:
        out["body"] = _track_info(anim.body)
    return out


def _nodes(stream) -> dict:
    from ..containers.mp4.movie import _scene_nodes
    return dict(sorted(Counter(n.type for n in _scene_nodes(stream)).items()))


def _scene_info(stream, cfg) -> dict:
    aus = stream.access_units
    last = aus[-1].time if aus else 0
    return {"config": _config(cfg), "timescale": stream.timescale, "access_units": len(aus),
            "duration_s": last / stream.timescale if stream.timescale else None,
            "nodes": _nodes(stream)}


def _fba(data: bytes) -> dict:
    from ..fba import decode_fba
    dec = decode_fba(data)
    a = dec.animation
    planes = dec.planes
    frames = sum(1 + p.skip for p in planes)
    fq = sorted({p.fap_quant for p in planes if p.fap_quant is not None})
    bq = sorted({p.bap_quant for p in planes if p.bap_quant is not None})
    return {"frames": frames, "frame_rate": dec.frame_rate,
            "duration_s": round(frames / dec.frame_rate, 6), "planes": len(planes),
            "intra_planes": sum(1 for p in planes if p.is_intra),
            "parts": [x for x, t in (("face", a.face), ("body", a.body)) if t is not None],
            "quantisers": {"fap_quant": fq, "bap_quant": bq},
            "bytes": len(data),
            "kbit_per_s": round(8 * len(data) * dec.frame_rate / frames / 1000, 3),
            "tracks": _animation(a)}


def _mp4(data: bytes, name: str) -> dict:
    from ..bifs.config import decode_bifs_config
    from ..containers.mp4.movie import load_mp4
    movie = load_mp4(data, name)
    f = movie.tracks.file
    tracks = []
    for t in f.tracks:
        d = {"track_id": t.track_id, "handler": t.handler, "sample_entry": t.sample_entry,
             "stream_type": t.stream_type_name, "oti": t.oti, "samples": len(t.samples),
             "sync_samples": sum(1 for s in t.samples if s.is_rap),
             "timescale": t.timescale, "duration_s": t.duration / t.timescale,
             "bytes": sum(len(s.data) for s in t.samples), "in_iod": t.track_id in f.iod_track_ids}
        if t.dsi is not None:
            d["dsi_hex"] = t.dsi.hex()
        if t.is_bifs:
            d["config"] = _config(decode_bifs_config(t.dsi, t.oti))
            d["role"] = ("scene" if t is movie.tracks.scene else
                         "animation" if t in movie.tracks.animations else "other BIFS stream")
        elif t.stream_type == 1:
            d["role"] = "object descriptors"
            if "mpod" in t.tref:
                d["mpod"] = t.tref["mpod"]
        tracks.append(d)
    anims = []
    for t, dec in movie.animations:
        fr = dec.frame_rate
        n = max((tr.nframes for tr in dec.tracks.values()), default=0)
        q = {}
        for nid, kind in dec.kinds.items():
            q[str(nid)] = kind
        anims.append({"track_id": t.track_id, "animated_nodes": q, "frames": n, "frame_rate": fr,
                      "duration_s": round(n / fr, 6) if fr else None,
                      "access_units": len(dec.frames),
                      "intra_frames": sum(1 for x in dec.frames if x["is_intra"]),
                      "tracks": {str(k): _track_info(v) for k, v in dec.tracks.items()}})
    return {"brands": [f.major_brand, *f.compatible_brands], "bytes": f.size,
            "duration_s": f.duration / f.timescale if f.timescale else None,
            "iod": ({"od_id": f.iod.od_id, "es_id_incs": f.iod.es_id_incs,
                     "profiles": {"OD": f.iod.od_profile, "scene": f.iod.scene_profile,
                                  "audio": f.iod.audio_profile, "visual": f.iod.visual_profile,
                                  "graphics": f.iod.graphics_profile}} if f.iod else None),
            "tracks": tracks,
            "scene": _scene_info(movie.scene.stream, movie.scene.config),
            "animations": anims}


def describe(data: bytes, path: str) -> dict:
    """The ``info`` dict of file bytes (``path``: for messages and an NHNT's companions)."""
    from ..io import Input, sniff
    name = "<stdin>" if path == "-" else path
    fmt = sniff(data, None if path == "-" else path)
    if fmt is None:
        raise InfoError(f"{name}: not a file fbacodec knows (no format recognises its content)")
    out = {"file": name, "kind": fmt.kind, "description": fmt.description, "bytes": len(data)}
    inp = Input(path, name, data, fmt)
    if fmt.kind == "fba":
        out.update(_fba(data))
    elif fmt.kind == "mp4":
        out.update(_mp4(data, name))
    elif fmt.domain == "animation":
        out["tracks"] = _animation(fmt.load(inp))
    else:
        scene = fmt.load(inp)
        out.update(_scene_info(scene.stream, scene.config))
        if fmt.kind in ("bifs", "nhnt"):
            out["oti"] = scene.meta.get("oti")
            out["dsi_hex"] = bytes(scene.meta.get("dsi", b"")).hex()
            out["au_bytes"] = scene.meta.get("au_sizes")
    return out


def _text(d: dict, indent: int = 0) -> list[str]:
    lines = []
    pad = "  " * indent
    for k, v in d.items():
        if isinstance(v, dict) and v and not (k == "nodes" and all(
                isinstance(c, int) for c in v.values())):
            lines.append(f"{pad}{k}:")
            lines += _text(v, indent + 1)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            lines.append(f"{pad}{k}:")
            for item in v:
                sub = _text(item, indent + 2)
                lines.append(f"{pad}  -" + sub[0][len(pad) + 3:] if sub else f"{pad}  -")
                lines += sub[1:]
        elif k == "nodes" and isinstance(v, dict) and all(isinstance(c, int)
                                                          for c in v.values()):
            lines.append(f"{pad}{k}: " + (", ".join(f"{t} x{c}" if c > 1 else t
                                                    for t, c in v.items()) or "none"))
        else:
            if isinstance(v, list) and len(v) > 12:
                v = ", ".join(map(str, v[:12])) + f", ... ({len(v)} in all)"
            lines.append(f"{pad}{k}: {v}")
    return lines


@click.command(context_settings=CONTEXT)
@click.argument("input", metavar="FILE")
@click.option("--json", "as_json", is_flag=True, help="Print the description as JSON.")
def info(input, as_json):
    """Say what FILE is and what it holds, from its content (not its extension).

    Kind, decoder config, tracks (MP4), nodes, frames, duration, frame rate and quantisers, for
    .fba, .fap, .bap, frames JSON, .bifs, .nhnt, .bt, scene JSON and .mp4 files.  '-' reads
    stdin.

    \b
    Examples:
      fbacodec info anger.fba
      fbacodec info scene.mp4 --json | python3 -m json.tool
      cat face.bt | fbacodec info -
    """
    with reporting():
        if input != "-" and Path(input).is_dir():
            raise InfoError(f"{input}: is a directory, not a file")
        data = read_input_bytes(input)
        d = describe(data, input)
        if as_json:
            echo_json(d)
        else:
            click.echo("\n".join(_text(d)))
