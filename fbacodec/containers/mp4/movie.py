"""A scene and its animation in one MP4 file: what ``fbacodec encode MODEL --animation ...``
writes and ``fbacodec decode scene.mp4`` reads (mp4.md §3, bifs-anim.md).

Writing (:func:`animated_scene_files`):

1. the model scene gets what the animation needs: an ID for every animated Face/Body node that
   has none (the next free IDs; nodeIDbits grows with them) and an ``AnimationStream { url
   "od:10" }`` appended to the root's children (replacing none: a scene that already holds one
   keeps it);
2. the frames are encoded as BIFS-Anim (:func:`fbacodec.bifsanim.encode_bifs_anim`) for those
   nodes: a face track animates the scene's Face node, a body track its Body node;
3. ``.mp4``: scene track 1, OD track 2, animation track 3 (:func:`.scene.scene_mp4`);
   ``.nhnt``: the scene's triple and ``<base>-anim.nhnt/.media/.info``; ``.bifs``: ``x.bifs``
   and ``x-anim.bifs``.

Reading (:func:`load_mp4`): the scene track decoded by the BIFS codec, every animation track by
the BIFS-Anim decoder with the node kinds of that scene; an animation track the scene's
AnimationStream URL names is preferred.

pixelMetric (issue 8 item 6): MP4Box's BT loader assumes pixel metrics when a scene has no
BIFSConfig (no InitialObjectDescriptor, or one without BIFSConfig).  With ``gpac_compat`` such a
scene gets ``pixelMetric = 1`` as MP4Box gives it (:func:`gpac_scene_config`); by default the
scene's own config (``pixelMetric = 0`` when nothing says otherwise) is kept.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace
from pathlib import Path

from ...errors import FbaCodecError
from .file import read_mp4
from .scene import SceneTracks, iod_from_bt, scene_mp4, scene_tracks

__all__ = ["ANIM_OD_ID", "Movie", "load_mp4", "node_kinds", "animated_scene",
           "animated_scene_files", "scene_only_mp4", "gpac_scene_config", "Mp4FileError"]

ANIM_OD_ID = 10


class Mp4FileError(FbaCodecError):
    """An MP4 request that cannot be met (an output kind, a scene without the node asked for)."""


def _walk(node, seen=None):
    from ...scene.model import Node
    seen = set() if seen is None else seen
    stack = [node]
    while stack:
        n = stack.pop()
        if not isinstance(n, Node) or id(n) in seen:
            continue
        seen.add(id(n))
        yield n
        for v in n.fields.values():
            if isinstance(v, Node):
                stack.append(v)
            elif isinstance(v, (list, tuple)):
                stack.extend(x for x in v if isinstance(x, Node))


def _scene_nodes(stream):
    seen: set = set()
    for au in stream.access_units:
        for c in au.commands:
            for attr in ("root", "node", "new", "value"):
                v = getattr(c, attr, None)
                for x in (v if isinstance(v, list) else [v]):
                    yield from _walk(x, seen)


def node_kinds(stream) -> dict[int, str]:
    """node ID -> ``"face"`` (Face), ``"body"`` (Body) or the node type, for every DEF'd node."""
    out = {}
    for n in _scene_nodes(stream):
        if n.node_id is not None:
            out[n.node_id] = {"Face": "face", "Body": "body"}.get(n.type, n.type)
    return out


def gpac_scene_config(scene):
    """The config MP4Box writes for a loaded scene: ``pixelMetric = 1`` when the scene has no
    BIFSConfig of its own (module docstring), else the scene's config."""
    if scene.config is None:
        return replace(scene.stream.config, pixel_metric=True)
    return scene.config


@dataclass
class Movie:
    """What fbacodec reads from an MP4: the scene (a :class:`fbacodec.scene.files.Scene`), the
    tracks, and the decoded animation tracks as ``(Mp4Track, BifsAnimDecoded)``."""
    scene: object
    tracks: SceneTracks
    animations: list = field(default_factory=list)

    def animation(self):
        """The one animation of the file as an Animation (face and/or body)."""
        if not self.animations:
            raise Mp4FileError(f"{self.scene.meta.get('source')}: the MP4 has no animation "
                               f"track (only a scene)")
        return self.animations[0][1].animation()


def load_mp4(data: bytes, name: str = "<mp4>", *, gpac_compat: bool = False,
             animations: bool = True, bap_step_table: str = "active") -> Movie:
    from ...bifs.codec import decode_stream
    from ...bifsanim import decode_bifs_anim
    from ...scene.files import Scene
    tracks = scene_tracks(read_mp4(data))
    st = tracks.scene.stream
    stream = decode_stream(st, gpac_compat=gpac_compat)
    f = tracks.file
    meta = {"kind": "mp4", "source": name, "names": {}, "oti": st.oti, "dsi": st.dsi,
            "timescale": st.timescale, "au_sizes": [len(s.data) for s in st.samples],
            "scene_track": tracks.scene.track_id,
            "iod": ({"objectDescriptorID": f.iod.od_id,
                     "sceneProfileLevelIndication": f.iod.scene_profile,
                     "graphicsProfileLevelIndication": f.iod.graphics_profile}
                    if f.iod else None)}
    movie = Movie(Scene(stream, stream.config, meta), tracks)
    if animations and tracks.animations:
        kinds = node_kinds(stream)
        named = [tracks.track_for_od(u.od_id) for u in _anim_urls(stream)]
        order = [t for t in named if t is not None and t in tracks.animations]
        order += [t for t in tracks.animations if t not in order]
        for t in order:
            movie.animations.append((t, decode_bifs_anim(t.stream, kinds,
                                                         bap_step_table=bap_step_table)))
    return movie


def _anim_urls(stream):
    from ...scene.model import ODUrl
    for n in _scene_nodes(stream):
        if n.type == "AnimationStream":
            for u in n.fields.get("url", []) or []:
                if isinstance(u, ODUrl):
                    yield u


def animated_scene(stream, animation, *, od_id: int = ANIM_OD_ID):
    """``(stream', [AnimNode...])``: a copy of the scene with IDs for the animated nodes and an
    AnimationStream pointing to OD ``od_id``, and the nodes to animate."""
    from ...bifsanim import AnimNode
    from ...scene.model import Node, ODUrl, SceneReplace
    s = copy.deepcopy(stream)
    first = next((c for au in s.access_units for c in au.commands
                  if isinstance(c, SceneReplace) and c.root is not None), None)
    if first is None:
        raise Mp4FileError("the model has no scene (no SceneReplace with a root node) to "
                           "animate")
    nodes = list(_scene_nodes(s))
    used = {n.node_id for n in nodes if n.node_id is not None}
    next_id = max(used, default=0) + 1
    out = []
    for kind, ntype, track in (("face", "Face", animation.face), ("body", "Body", animation.body)):
        if track is None:
            continue
        found = [n for n in nodes if n.type == ntype]
        if not found:
            raise Mp4FileError(f"the animation has {'FAPs' if kind == 'face' else 'BAPs'} but "
                               f"the model has no {ntype} node to animate")
        node = found[0]
        if node.node_id is None:
            node.node_id = next_id
            next_id += 1
        out.append(AnimNode(node.node_id, kind, track))
    if not out:
        raise Mp4FileError("the animation has no frames")
    root = first.root
    if not any(n.type == "AnimationStream" for n in nodes):
        if "children" not in _field_names(root.type):
            raise Mp4FileError(f"the scene root {root.type} has no children field to hold the "
                               f"AnimationStream node")
        root.fields["children"] = list(root.fields.get("children", [])) + [
            Node("AnimationStream", {"url": [ODUrl(od_id)]})]
    return s, out


def _field_names(ntype: str) -> set[str]:
    from ...bifs import nodetables as nt
    return {f.name for f in nt.node_def(ntype).fields}


def _encode(scene_stream, config, *, use_names, predictive, gpac_compat, gpac_pad):
    from ...scene.files import encode_scene
    return encode_scene(scene_stream, config, use_names=use_names, predictive=predictive,
                        gpac_compat=gpac_compat, gpac_pad=gpac_pad)


def scene_only_mp4(scene, *, use_names=False, predictive=False, gpac_compat=False,
                   gpac_pad=False, creation_time=None) -> bytes:
    """A scene as MP4Box writes it (``scene``: a :class:`fbacodec.scene.files.Scene`)."""
    cfg = gpac_scene_config(scene) if gpac_compat else scene.config
    enc = _encode(scene.stream, cfg, use_names=use_names, predictive=predictive,
                  gpac_compat=gpac_compat, gpac_pad=gpac_pad)
    return scene_mp4(enc, creation_time=creation_time, **iod_from_bt(scene.meta.get("iod")))


def animated_scene_files(scene, animation, path: str, *, fba_options=None, use_names=False,
                         predictive=False, gpac_compat=False, gpac_pad=False,
                         random_access: bool = True, creation_time=None):
    """``([(path, bytes), ...], report)`` for a scene + animation output (module docstring);
    ``animation`` None writes the scene alone (``.mp4`` only)."""
    from ...bifsanim import encode_bifs_anim
    from ...containers.bifsfile import write_bifs_file
    from ...containers.nhnt import nhnt_base, nhnt_bytes
    ext = Path(path).suffix.lower() if path != "-" else ".mp4"
    if ext not in (".mp4", ".nhnt", ".bifs"):
        raise Mp4FileError(f"{path}: a scene with its animation is written as .mp4, .nhnt or "
                           f".bifs")
    cfg = gpac_scene_config(scene) if gpac_compat else scene.config
    if animation is None:
        if ext != ".mp4":
            raise Mp4FileError(f"{path}: without --animation a scene goes to .mp4 here")
        data = scene_only_mp4(scene, use_names=use_names, predictive=predictive,
                              gpac_compat=gpac_compat, gpac_pad=gpac_pad,
                              creation_time=creation_time)
        return [(path, data)], {"output": [path], "bytes": len(data), "tracks": 1}
    stream, nodes = animated_scene(scene.stream, animation)
    if cfg is not None:
        cfg = replace(cfg)
    enc = _encode(stream, cfg, use_names=use_names, predictive=predictive,
                  gpac_compat=gpac_compat, gpac_pad=gpac_pad)
    from ...bifs.config import decode_bifs_config
    scfg = decode_bifs_config(enc.dsi, enc.oti)
    anim = encode_bifs_anim(nodes, fba_options, node_id_bits=scfg.node_id_bits,
                            random_access=random_access, route_id_bits=scfg.route_id_bits)
    report = {"scene_bytes": enc.total_bytes, "scene_access_units": len(enc.samples),
              "animation": anim.report, "animated_nodes": {n.node_id: n.kind for n in nodes}}
    if ext == ".mp4":
        data = scene_mp4(enc, animation=anim.stream, anim_od_id=ANIM_OD_ID,
                         creation_time=creation_time, **iod_from_bt(scene.meta.get("iod")))
        files = [(path, data)]
    elif ext == ".nhnt":
        base = nhnt_base(path)
        files = []
        for b, s in ((base, enc), (base + "-anim", anim.stream)):
            nh, media, info = nhnt_bytes(s)
            files += [(b + ".nhnt", nh), (b + ".media", media), (b + ".info", info)]
    else:
        stem = path[:-len(".bifs")]
        files = [(path, write_bifs_file(enc)), (stem + "-anim.bifs", write_bifs_file(anim.stream))]
    report["output"] = [p for p, _ in files]
    report["bytes"] = sum(len(d) for _, d in files)
    return files, report
