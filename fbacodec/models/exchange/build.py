"""Turn an imported mesh (with morph targets) into an MPEG-4 face model (a BIFS scene).

The scene::

    Group { children [ Face {
      fap DEF FAP FAP {}
      fdp FDP {
        featurePointsCoord Coordinate { the 84 feature points, standard order }
        faceSceneGraph [ QuantizationParameter { chosen by --max-error }
                         DEF FACE Shape { Appearance, IndexedFaceSet { coord, [texCoord],
                                                                       [normal], coordIndex } } ]
        faceDefTables [ FaceDefTables { fapID f, faceDefMesh [ FaceDefMesh {
                          faceSceneGraphNode USE FACE, intervalBorders, coordIndex,
                          displacements } ] } ... ] } } ] }

Morph targets become FaceDefMesh tables (``deformation.md`` §2) that reproduce each target when
its FAP takes the target's value ``A`` (its mapping ``value``, else ``--amplitude``): with one
target on a FAP the table has one interval ``[-L, L]`` and D = delta / (FAPU x A) (the motion is
linear in F, the target is reached at F = A); with a positive and a negative target, borders
``[-L, 0, L]`` and each side's D = delta / (FAPU x |A|) (negative side: per unit moved towards
negative values, the convention of ``deformation.md`` §2).  L = the larger of |A| and the FAP's
default range.  FAPU come from the feature points as the decoder computes them (§5), from the
float32 coordinates written in ``featurePointsCoord``.

The QuantizationParameter is the first element of ``faceSceneGraph``, after
``featurePointsCoord``, so that GPAC's coordIndex bit-count quirk (``bifs.md`` §4.5) cannot
strike; its bits are the fewest that keep every position and texture coordinate within
``max_error`` (normals are not quantised: §4.6).
"""

from __future__ import annotations

import json
import warnings
from importlib import resources
from pathlib import Path

import numpy as np

from ...bits import bitsize
from ...errors import EncodeError, FormatWarning, ParseError
from ...scene.model import AccessUnit, BifsConfig, BifsStream, Node, SceneReplace
from ...tables import fap_by_name, faps
from ..synthetic import FEATURE_POINTS
from .mesh import MeshData
from .qp import choose_bits, qp_node, snap

__all__ = ["build_face_model", "resolve_mapping", "resolve_feature_points", "FAPU_POINTS",
           "DEFAULT_AMPLITUDE", "mirror_fap", "MorphTargetWarning"]

#: the feature points the FAPU need (fba-stream.md §9.1)
FAPU_POINTS = ("2.2", "3.1", "3.3", "3.5", "3.6", "8.3", "8.4", "9.15")
#: FAP value at which a target mapped by FAP name (without a value) is reached
DEFAULT_AMPLITUDE = 1024
BUILTIN_MAPPINGS = ("arkit", "arkit-mirror")

_MIRROR_PAIRS = ((6, 7), (8, 9), (10, 11), (12, 13), (19, 20), (21, 22), (23, 24), (25, 26),
                 (27, 28), (29, 30), (31, 32), (33, 34), (35, 36), (37, 38), (39, 40), (41, 42),
                 (53, 54), (55, 56), (57, 58), (59, 60), (61, 62), (65, 66), (67, 68))
_MIRROR_NEGATE = (15, 23, 24, 43, 49, 50, 64)


class MorphTargetWarning(FormatWarning):
    """A morph target was left out of the model (conflict or no FAP)."""


def mirror_fap(fap: int, value: float) -> tuple[int, float]:
    """The mirror rule of ``models.md`` §2: swap the _l_/_r_ pair, then negate the FAPs whose
    positive direction is a fixed side."""
    for a, b in _MIRROR_PAIRS:
        if fap == a:
            fap = b
            break
        if fap == b:
            fap = a
            break
    if fap in _MIRROR_NEGATE:
        value = -value
    return fap, value


# --- mapping -----------------------------------------------------------------------------------

def _builtin(name: str) -> dict:
    with resources.files("fbacodec.models").joinpath("data/arkit52.json").open("rb") as f:
        doc = json.load(f)
    if name == "arkit-mirror":
        doc["mirror_lr"] = True
    return doc


def _fap_number(v, where: str, source: str) -> int:
    if isinstance(v, bool):
        v = None
    if isinstance(v, int) and 3 <= v <= 68:
        return v
    if isinstance(v, str):
        row = fap_by_name().get(v)
        if row is not None and row.fap >= 3:
            return row.fap
        if v.isdigit() and 3 <= int(v) <= 68:
            return int(v)
    raise ParseError(f"{where}: unknown FAP {v!r} (a low-level FAP 3..68, by number or by name "
                     f"as in fba-stream.md §9.2)", source=source)


def resolve_mapping(mapping, target_names: list[str], amplitude: float | None,
                    model_name: str = "<model>") -> list[tuple[str, list[tuple[int, float]]]]:
    """``[(target, [(fap, value), ...]), ...]`` in mapping order.  ``mapping``: None (targets
    named like FAPs; an all-ARKit model gets the ARKit mapping), ``"arkit"``,
    ``"arkit-mirror"``, a JSON file path or an already parsed dict.  A list of two FAPs
    splits the target between the face's left and right halves."""
    amp = DEFAULT_AMPLITUDE if amplitude is None else amplitude
    if not amp or amp != amp:
        raise EncodeError(f"--amplitude must be a non-zero FAP value (got {amplitude})")
    builtin = False
    source = model_name
    if mapping is None:
        by_name = [t for t in target_names if t in fap_by_name() and fap_by_name()[t].fap >= 3]
        arkit = _builtin("arkit")["targets"]
        if not by_name and any(t in arkit for t in target_names):
            warnings.warn(f"{model_name}: morph targets have ARKit names: using the ARKit "
                          f"mapping (models.md §5, ARKit Left = the face's own left; "
                          f"--mapping arkit-mirror for the other reading)", FormatWarning)
            mapping, builtin = _builtin("arkit"), True
            source = "the ARKit mapping"
        else:
            out = []
            for t in target_names:
                if t in by_name:
                    out.append((t, [(fap_by_name()[t].fap, float(amp))]))
                else:
                    warnings.warn(f"{model_name}: morph target {t!r} is not named like a FAP "
                                  f"(and no --mapping names it): left out", MorphTargetWarning)
            return out
    elif isinstance(mapping, str) and mapping in BUILTIN_MAPPINGS:
        mapping, builtin, source = _builtin(mapping), True, f"the {mapping} mapping"
    elif isinstance(mapping, (str, Path)):
        source = str(mapping)
        try:
            text = Path(mapping).read_text(encoding="utf-8-sig")
        except OSError as e:
            raise ParseError(f"cannot read ({e.strerror or e})", source=source) from None
        except UnicodeDecodeError:
            raise ParseError("not UTF-8 text", source=source) from None
        try:
            mapping = json.loads(text)
        except json.JSONDecodeError as e:
            raise ParseError(f"not valid JSON ({e.msg})", source=source, line=e.lineno,
                             column=e.colno) from None
    if not isinstance(mapping, dict) or not isinstance(mapping.get("targets"), dict):
        raise ParseError('a mapping is a JSON object {"format": "fbacodec-morph-mapping", '
                         '"targets": {TARGET: {"fap": F, "value": A}, ...}}', source=source)
    fmt = mapping.get("format", "fbacodec-morph-mapping")
    if fmt != "fbacodec-morph-mapping":
        raise ParseError(f"format: {fmt!r} is not \"fbacodec-morph-mapping\"", source=source)
    mirror = mapping.get("mirror_lr", False)
    if not isinstance(mirror, bool):
        raise ParseError(f"mirror_lr: {mirror!r} is not true/false", source=source)
    names = set(target_names)
    out = []
    for t, entry in mapping["targets"].items():
        where = f"targets.{t}"
        if t not in names:
            if builtin:
                continue
            raise ParseError(f"{where}: the model has no morph target {t!r} (it has "
                             f"{', '.join(map(repr, target_names)) or 'none'})", source=source)
        if isinstance(entry, (int, str)):
            entry = {"fap": entry}
        if not isinstance(entry, dict) or "fap" not in entry:
            raise ParseError(f"{where}: expected {{\"fap\": F, \"value\": A}}", source=source)
        unknown = set(entry) - {"fap", "value"}
        if unknown:
            raise ParseError(f"{where}.{sorted(unknown)[0]}: unknown key", source=source)
        fap_v = entry["fap"]
        val_v = entry.get("value", amp)
        fap_list = fap_v if isinstance(fap_v, list) else [fap_v]
        val_list = val_v if isinstance(val_v, list) else [val_v] * len(fap_list)
        if not 1 <= len(fap_list) <= 2 or len(val_list) != len(fap_list):
            raise ParseError(f"{where}: \"fap\" is one FAP or a [left, right] pair, with as many "
                             f"values", source=source)
        pairs = []
        for f, v in zip(fap_list, val_list):
            fap = _fap_number(f, f"{where}.fap", source)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v == 0 or v != v:
                raise ParseError(f"{where}.value: {v!r} is not a non-zero number", source=source)
            pairs.append(mirror_fap(fap, float(v)) if mirror else (fap, float(v)))
        if mirror and len(pairs) == 2:
            pairs.reverse()                    # keep [left, right] order after the swap
        out.append((t, pairs))
    for t in target_names:
        if t not in {o[0] for o in out}:
            warnings.warn(f"{model_name}: morph target {t!r} is not in {source}: left out",
                          MorphTargetWarning)
    return out


# --- feature points ----------------------------------------------------------------------------

def _default_points() -> dict:
    with resources.files("fbacodec.models").joinpath("data/default-face-points.json").open(
            "rb") as f:
        return json.load(f)


def _is_default_topology(mesh: MeshData) -> bool:
    import hashlib
    d = _default_points()
    if len(mesh.positions) != d["vertex_count"]:
        return False
    tris = np.ascontiguousarray(mesh.triangles, dtype="<i8")
    return hashlib.sha256(tris.tobytes()).hexdigest() == d["triangles_sha256"]


def _affine_fit(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """4x3 least-squares affine map src -> dst."""
    a = np.hstack([src, np.ones((len(src), 1))])
    m, *_ = np.linalg.lstsq(a, dst, rcond=None)
    return m


def resolve_feature_points(spec, mesh: MeshData, positions: np.ndarray) -> tuple[dict, list]:
    """``({name: xyz}, [estimated names])`` from a feature point JSON file / dict (name ->
    vertex index or [x, y, z]), or from the default topology.  Points the FAPU need must be
    given; the others are estimated from the default face by an affine fit on the given ones."""
    source = mesh.source
    given: dict[str, np.ndarray] = {}
    if spec is None:
        if not _is_default_topology(mesh):
            raise ParseError("no feature points: give --feature-points FILE.json (feature point "
                             "name -> vertex index or [x, y, z]); only a mesh with the default "
                             "face's topology brings its own", source=source)
        pts = _default_points()["points"]
        on_mesh = [n for n in FEATURE_POINTS if "vertex" in pts[n]]
        for n in on_mesh:
            given[n] = positions[pts[n]["vertex"]]
        # the points on no FACE vertex (pupils, tongue, teeth, 7.1) follow the mesh's placement
        m = _affine_fit(np.array([pts[n]["xyz"] for n in on_mesh]),
                        np.array([given[n] for n in on_mesh]))
        for n in FEATURE_POINTS:
            if n not in given:
                given[n] = np.append(np.array(pts[n]["xyz"]), 1.0) @ m
    else:
        if isinstance(spec, (str, Path)):
            source = str(spec)
            try:
                doc = json.loads(Path(spec).read_text(encoding="utf-8-sig"))
            except OSError as e:
                raise ParseError(f"cannot read ({e.strerror or e})", source=source) from None
            except UnicodeDecodeError:
                raise ParseError("not UTF-8 text", source=source) from None
            except json.JSONDecodeError as e:
                raise ParseError(f"not valid JSON ({e.msg})", source=source, line=e.lineno,
                                 column=e.colno) from None
        else:
            doc, source = spec, "<feature points>"
        points = doc.get("points") if isinstance(doc, dict) and "points" in doc else doc
        if not isinstance(points, dict):
            raise ParseError('feature points are a JSON object {"points": {"2.1": VERTEX or '
                             '[x, y, z], ...}}', source=source)
        for name, v in points.items():
            where = f"points.{name}"
            if name not in FEATURE_POINTS:
                raise ParseError(f"{where}: {name!r} is not an MPEG-4 feature point (2.1 .. "
                                 f"11.6, models.md §1)", source=source)
            if isinstance(v, dict):
                v = v.get("vertex", v.get("xyz"))
            if isinstance(v, int) and not isinstance(v, bool):
                if not 0 <= v < len(positions):
                    raise ParseError(f"{where}: vertex index {v} is out of range (the mesh has "
                                     f"{len(positions)} vertices)", source=source)
                given[name] = positions[v]
            elif (isinstance(v, list) and len(v) == 3
                  and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
                given[name] = np.array(v, dtype=np.float64)
            else:
                raise ParseError(f"{where}: {v!r} is neither a vertex index nor [x, y, z]",
                                 source=source)
    missing = [n for n in FAPU_POINTS if n not in given]
    if missing:
        raise ParseError(f"feature point(s) {', '.join(missing)} missing: the FAPU need "
                         f"{', '.join(FAPU_POINTS)} (fba-stream.md §9.1)", source=source)
    default = {n: np.array(p["xyz"]) for n, p in _default_points()["points"].items()}
    known = [n for n in FEATURE_POINTS if n in given]
    m = _affine_fit(np.array([default[n] for n in known]), np.array([given[n] for n in known]))
    estimated = [n for n in FEATURE_POINTS if n not in given]
    out = dict(given)
    for n in estimated:
        out[n] = np.append(default[n], 1.0) @ m
    return out, estimated


def _fapu(fp32: dict, source: str) -> dict:
    """Signed FAPU from float32 feature points; non-positive = a mirrored/mislabelled model."""
    defs = {"IRISD": ("3.1", "3.3", 1), "ES": ("3.5", "3.6", 0), "ENS": ("3.5", "9.15", 1),
            "MNS": ("9.15", "2.2", 1), "MW": ("8.3", "8.4", 0)}
    out = {"AU": 1e-5}
    for unit, (a, b, axis) in defs.items():
        v = (float(fp32[a][axis]) - float(fp32[b][axis])) / 1024.0
        if not v > 0:
            raise ParseError(f"FAPU {unit}0 = {a}.{'xy'[axis]} - {b}.{'xy'[axis]} = {v * 1024:g} "
                             f"is not positive: feature points {a} and {b} are mislabelled or "
                             f"the model is mirrored (+x must be the face's left, +y up)",
                             source=source)
        out[unit] = v
    return out


# --- the scene ---------------------------------------------------------------------------------

def _vec_list(a) -> list[tuple[float, ...]]:
    return [tuple(r) for r in (np.asarray(a, dtype=np.float32) + np.float32(0.0))
            .astype(np.float64).tolist()]


def build_face_model(mesh: MeshData, *, feature_points=None, mapping=None,
                     max_error: float | None = None, amplitude: float | None = None
                     ) -> tuple[BifsStream, BifsConfig, dict]:
    """``(stream, config, report)``: the face model of ``mesh`` (see the module doc).  The
    report says which QP bits were chosen, which targets were kept and which points were
    estimated."""
    pos = np.asarray(mesh.positions, dtype=np.float64)
    if len(pos) == 0 or len(mesh.triangles) == 0:
        raise ParseError("the mesh has no triangles", source=mesh.source)
    if not np.isfinite(pos).all():
        raise ParseError("vertex positions are not all finite numbers", source=mesh.source)
    diag = float(np.linalg.norm(pos.max(0) - pos.min(0)))
    if max_error is None:
        max_error = diag / 1000.0 if diag > 0 else 1e-3
    pchoice = choose_bits(pos, max_error, what="vertex positions")
    spos = snap(pos, pchoice.lo, pchoice.hi, pchoice.bits).astype(np.float64)
    tchoice = None
    if mesh.texcoords is not None:
        tchoice = choose_bits(mesh.texcoords, max_error, what="texture coordinates",
                              scalar_bounds=True)
    fp, estimated = resolve_feature_points(feature_points, mesh, spos)
    fp32 = {n: np.asarray(v, dtype=np.float32) for n, v in fp.items()}
    fapu = _fapu(fp32, mesh.source if feature_points is None else str(feature_points))
    rows = {r.fap: r for r in faps()}
    entries = resolve_mapping(mapping, list(mesh.targets), amplitude, mesh.source)

    # one target per (FAP, sign): the first the mapping lists
    chosen: dict[tuple[int, int], tuple[str, float, np.ndarray]] = {}
    dropped: dict[tuple[int, int], list[str]] = {}
    mid_x = float(fp32["9.15"][0])
    for target, pairs in entries:
        delta = np.asarray(mesh.targets[target], dtype=np.float64)
        if len(pairs) == 2:
            x = pos[:, 0] - mid_x
            weights = [np.where(x > 0, 1.0, np.where(x == 0, 0.5, 0.0)),
                       np.where(x < 0, 1.0, np.where(x == 0, 0.5, 0.0))]
        else:
            weights = [np.ones(len(pos))]
        for (fap, value), w in zip(pairs, weights):
            key = (fap, 1 if value > 0 else -1)
            if key in chosen:
                dropped.setdefault(key, []).append(target)
                continue
            chosen[key] = (target, value, delta * w[:, None])
    for (fap, sign), others in dropped.items():
        warnings.warn(f"{mesh.source}: morph targets {chosen[(fap, sign)][0]!r} and "
                      f"{', '.join(map(repr, others))} map to FAP {fap} "
                      f"({rows[fap].name}) with {'positive' if sign > 0 else 'negative'} values; "
                      f"one FaceDefMesh holds one: keeping {chosen[(fap, sign)][0]!r} (the first "
                      f"in the mapping), leaving out {', '.join(map(repr, others))}",
                      MorphTargetWarning)

    face_shape = Node("Shape", {}, node_id=2, name="FACE")
    fap_node = Node("FAP", {}, node_id=1, name="FAP")
    ifs = {"coord": Node("Coordinate", {"point": _vec_list(spos)})}
    if mesh.texcoords is not None:
        ifs["texCoord"] = Node("TextureCoordinate", {"point": _vec_list(mesh.texcoords)})
    if mesh.normals is not None:
        n = np.asarray(mesh.normals, dtype=np.float64)
        n = n / np.linalg.norm(n, axis=1, keepdims=True).clip(1e-12)
        ifs["normal"] = Node("Normal", {"vector": _vec_list(n)})
    tri = np.asarray(mesh.triangles, dtype=np.int64)
    ci = np.full((len(tri), 4), -1, dtype=np.int64)
    ci[:, :3] = tri
    ifs["coordIndex"] = ci.ravel().tolist()
    ifs["creaseAngle"] = 1.0 if mesh.normals is None else 0.0
    if ifs["creaseAngle"] == 0.0:
        del ifs["creaseAngle"]
    face_shape.fields["appearance"] = Node("Appearance", {"material": Node("Material", {
        "diffuseColor": (0.875, 0.71875, 0.625)})})
    face_shape.fields["geometry"] = Node("IndexedFaceSet", ifs)

    tables = []
    kept = {}
    for fap in sorted({f for f, _ in chosen}):
        row = rows[fap]
        unit = fapu[row.unit]
        pos_t, neg_t = chosen.get((fap, 1)), chosen.get((fap, -1))
        moved = np.zeros(len(pos), dtype=bool)
        for t in (pos_t, neg_t):
            if t is not None:
                moved |= np.abs(t[2]).max(axis=1) > 0
        idx = np.nonzero(moved)[0]
        limit = max(int(row.default_intra_range or 0) * int(row.qp),
                    int(np.ceil(max(abs(t[1]) for t in (pos_t, neg_t) if t is not None))))
        if pos_t is not None and neg_t is not None:
            borders = [-limit, 0, limit]
            dneg = neg_t[2][idx] / (unit * abs(neg_t[1]))
            dpos = pos_t[2][idx] / (unit * pos_t[1])
            disp = np.stack([dneg, dpos], axis=1).reshape(-1, 3)
        else:
            t = pos_t or neg_t
            borders = [-limit, limit]
            disp = t[2][idx] / (unit * t[1])
        for t in (pos_t, neg_t):
            if t is not None:
                kept[t[0]] = kept.get(t[0], []) + [(fap, t[1])]
        tables.append(Node("FaceDefTables", {"fapID": fap, "faceDefMesh": [Node("FaceDefMesh", {
            "faceSceneGraphNode": face_shape, "intervalBorders": borders,
            "coordIndex": idx.tolist(), "displacements": _vec_list(disp)})]}))

    fdp = Node("FDP", {
        "featurePointsCoord": Node("Coordinate", {"point": _vec_list(
            [fp32[n] for n in FEATURE_POINTS])}),
        "faceSceneGraph": [qp_node(pchoice, tchoice), face_shape]})
    if tables:
        fdp.fields["faceDefTables"] = tables
    root = Node("Group", {"children": [Node("Face", {"fap": fap_node, "fdp": fdp})]})
    cfg = BifsConfig(node_id_bits=max(1, bitsize(2)))
    stream = BifsStream(cfg, [AccessUnit(0, [SceneReplace(root, use_names=True)])])
    report = {"vertices": len(pos), "triangles": len(tri), "max_error": max_error,
              "position_bits": pchoice.bits, "position_error": pchoice.error,
              "texcoord_bits": tchoice.bits if tchoice else None,
              "fapu": fapu, "targets": {t: [{"fap": f, "value": v} for f, v in kv]
                                        for t, kv in kept.items()},
              "left_out": sorted({t for ts in dropped.values() for t in ts}),
              "estimated_feature_points": estimated}
    return stream, cfg, report
