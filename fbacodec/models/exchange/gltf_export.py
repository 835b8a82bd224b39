"""Deformed models as glTF 2.0 (.glb) that an ordinary viewer plays at the stream's frame rate.

The export is the exact compact form of the deformation engine (:mod:`fbacodec.models.deform`),
with no per-frame vertex data:

* every deformed Coordinate's targets become **morph targets** (sparse accessors: only the
  vertices a target moves are stored): one per (FaceDefMesh, interval) with weight
  ``FAPU x covered length of the interval``, one per non-zero BodyDefTable key row with the
  paper's interpolation weight; a FaceDefMesh is linear inside an interval and the engine sums
  weight x target, so the morphed mesh equals the engine's mesh at every frame;
* every BIFS Transform becomes two glTF nodes, because glTF has no ``center`` /
  ``scaleOrientation``: the outer node carries translation + center, rotation x
  scaleOrientation and scale (animated: FaceDefTransforms, BAP joint rotations, HumanoidRoot
  translation), the inner one the constant -center / scaleOrientation^-1; BIFS T C R SR S SR^-1
  C^-1 is their product exactly;
* the body's segments (Shapes under H-Anim joint Transforms) ride their joint nodes: a BIFS body
  has no skin weights (a Shape lies under exactly one Transform), so the node hierarchy is the
  exact equivalent of a skin whose every vertex has one joint with weight 1;
* one animation, key times = frame number / frame rate (from the first frame), LINEAR samplers
  (exact at every frame; in-between values are the viewer's interpolation).

Written with pygltflib.  Positions and weights are float32 (glTF's type), so a reader
reproduces the engine within float32 rounding.
"""

from __future__ import annotations

import numpy as np

__all__ = ["export_glb", "gltf_document"]


class _Blob:
    """The binary chunk: bufferViews and accessors appended as arrays."""

    def __init__(self, gltf):
        self.gltf = gltf
        self.data = bytearray()

    def view(self, array: np.ndarray, target: int | None = None) -> int:
        import pygltflib as g
        while len(self.data) % 4:
            self.data.append(0)
        raw = np.ascontiguousarray(array).tobytes()
        self.gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(self.data),
                                                  byteLength=len(raw), target=target))
        self.data += raw
        return len(self.gltf.bufferViews) - 1

    def accessor(self, array: np.ndarray, type_: str, *, target: int | None = None,
                 minmax: bool = False) -> int:
        import pygltflib as g
        a = np.asarray(array)
        comp = {np.dtype(np.float32): g.FLOAT, np.dtype(np.uint32): g.UNSIGNED_INT}[a.dtype]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[type_]
        acc = g.Accessor(bufferView=self.view(a, target), componentType=comp,
                         count=len(a) // width if a.ndim == 1 and width > 1 else len(a),
                         type=type_)
        if minmax:
            flat = a.reshape(-1, width)
            acc.min = flat.min(axis=0).astype(float).tolist()
            acc.max = flat.max(axis=0).astype(float).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def sparse_target(self, count: int, indices: np.ndarray, values: np.ndarray) -> int:
        """A VEC3 float accessor of ``count`` zeros except ``values`` at ``indices``."""
        import pygltflib as g
        order = np.argsort(indices, kind="stable")
        idx, val = indices[order], values[order]
        uniq, start = np.unique(idx, return_index=True)
        summed = np.add.reduceat(val, start, axis=0) if len(idx) else val
        summed = summed.astype(np.float32)
        # min/max of the whole accessor: the zeros count only where some vertex is not listed
        zero = np.zeros(3) if len(uniq) < count else np.full(3, np.nan)
        full_min = np.fmin(summed.min(axis=0), zero) if len(summed) else np.zeros(3)
        full_max = np.fmax(summed.max(axis=0), zero) if len(summed) else np.zeros(3)
        acc = g.Accessor(componentType=g.FLOAT, count=count, type="VEC3", byteOffset=None,
                         min=full_min.astype(float).tolist(), max=full_max.astype(float).tolist())
        if len(uniq):
            acc.sparse = g.Sparse(count=len(uniq),
                                  indices=g.AccessorSparseIndices(
                                      bufferView=self.view(uniq.astype(np.uint32)),
                                      componentType=g.UNSIGNED_INT),
                                  values=g.AccessorSparseValues(bufferView=self.view(summed)))
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def _quat(m: np.ndarray) -> np.ndarray:
    from ..deform.rotation import quaternion_from_matrix
    return quaternion_from_matrix(m)


def _rot(axis_angle) -> np.ndarray:
    from ..deform.rotation import axis_angle_matrix
    r = np.asarray(axis_angle, dtype=np.float64)
    return axis_angle_matrix(r[:3], r[3]) if np.linalg.norm(r[:3]) > 0 else np.eye(3)


def gltf_document(frames, *, name: str = "fbacodec"):
    """(pygltflib.GLTF2, binary blob) for a :class:`~fbacodec.models.deform.Frames`."""
    import pygltflib as g
    d = frames.deformer
    T = frames.nframes
    gl = g.GLTF2(asset=g.Asset(generator="fbacodec", version="2.0"))
    gl.scenes.append(g.Scene(name=name, nodes=[]))
    gl.scene = 0
    blob = _Blob(gl)
    outer, inner = [], []
    for gn in d.graph:
        label = gn.node.name or gn.node.type
        if gn.is_transform:
            sr = _rot(gn.scale_orientation)
            r0 = _rot(gn.rotation)
            node = g.Node(name=label,
                          translation=(gn.translation + gn.center).astype(float).tolist(),
                          rotation=_quat(r0 @ sr).astype(float).tolist(),
                          scale=gn.scale.astype(float).tolist())
            gl.nodes.append(node)
            o = len(gl.nodes) - 1
            i = o
            if np.any(gn.center != 0) or np.any(sr != np.eye(3)):
                gl.nodes.append(g.Node(name=label + " (center)",
                                       translation=(-(sr.T @ gn.center)).astype(float).tolist(),
                                       rotation=_quat(sr.T).astype(float).tolist()))
                i = len(gl.nodes) - 1
                node.children.append(i)
        else:
            gl.nodes.append(g.Node(name=label))
            o = i = len(gl.nodes) - 1
        outer.append(o)
        inner.append(i)
        if gn.parent < 0:
            gl.scenes[0].nodes.append(o)
        else:
            gl.nodes[inner[gn.parent]].children.append(o)

    times = blob.accessor(frames.times.astype(np.float32), "SCALAR", minmax=True)
    anim = g.Animation(name=name, samplers=[], channels=[])

    def channel(node: int, path: str, values: np.ndarray, type_: str) -> None:
        anim.samplers.append(g.AnimationSampler(input=times, output=blob.accessor(
            values.astype(np.float32), type_), interpolation=g.ANIM_LINEAR))
        anim.channels.append(g.AnimationChannel(sampler=len(anim.samplers) - 1,
                                                target=g.AnimationChannelTarget(node=node,
                                                                                path=path)))

    # Transforms: only the fields that change
    for gi, gn in enumerate(d.graph):
        if gi not in frames.rotations:
            continue
        sr = _rot(gn.scale_orientation)
        tr = frames.translations[gi] + gn.center
        rot = frames.rotations[gi] @ sr
        sc = frames.scales[gi]
        if np.any(tr != tr[:1]) or np.any(tr[0] != gn.translation + gn.center):
            channel(outer[gi], "translation", tr, "VEC3")
        if np.any(rot != rot[:1]) or np.any(rot[0] != _rot(gn.rotation) @ sr):
            channel(outer[gi], "rotation", _quat(rot), "VEC4")
        if np.any(sc != sc[:1]) or np.any(sc[0] != gn.scale):
            channel(outer[gi], "scale", sc, "VEC3")

    # meshes: one per (Coordinate, triangles); morph targets per Coordinate
    materials: dict[tuple, int] = {}
    for inst in d.instances:
        if not len(inst.triangles):
            continue
        ct = d.coords[id(inst.coordinate)]
        targets = list(zip(ct.indices, ct.vectors))
        if inst.corner_colours is not None and not inst.colours_per_vertex:
            # colours per face or per corner: every triangle corner becomes its own vertex
            # (positions and morph targets gathered by corner, still exact)
            corner = inst.triangles.ravel()
            pos = ct.neutral[corner].astype(np.float32)
            tri_idx = np.arange(len(corner), dtype=np.uint32)
            colours = inst.corner_colours.reshape(-1, 3)
            expanded = []
            for idx, vec in targets:
                dense = np.zeros((len(ct.neutral), 3))
                np.add.at(dense, idx, vec)
                moved = np.nonzero(np.any(dense[corner] != 0, axis=1))[0]
                expanded.append((moved, dense[corner][moved]))
            targets = expanded
        else:
            pos = ct.neutral.astype(np.float32)
            tri_idx = inst.triangles.astype(np.uint32).ravel()
            colours = None
            if inst.corner_colours is not None:        # per vertex: corner colour = vertex colour
                colours = np.zeros((len(pos), 3))
                colours[inst.triangles.ravel()] = inst.corner_colours.reshape(-1, 3)
        N = len(pos)
        attrs = g.Attributes(POSITION=blob.accessor(pos, "VEC3", target=g.ARRAY_BUFFER,
                                                    minmax=True))
        if colours is not None:
            attrs.COLOR_0 = blob.accessor(colours.astype(np.float32), "VEC3",
                                          target=g.ARRAY_BUFFER)
        prim = g.Primitive(attributes=attrs,
                           indices=blob.accessor(tri_idx, "SCALAR",
                                                 target=g.ELEMENT_ARRAY_BUFFER))
        colour = (1.0, 1.0, 1.0) if colours is not None else \
            tuple(np.round(inst.colour, 6).tolist())
        if colour not in materials:
            gl.materials.append(g.Material(
                name=f"diffuse {colour}", doubleSided=True,
                pbrMetallicRoughness=g.PbrMetallicRoughness(
                    baseColorFactor=list(colour) + [1.0], metallicFactor=0.0,
                    roughnessFactor=0.7)))
            materials[colour] = len(gl.materials) - 1
        prim.material = materials[colour]
        n_t = len(targets)
        mesh = g.Mesh(name=inst.name, primitives=[prim])
        if n_t:
            prim.targets = [g.Attributes(POSITION=blob.sparse_target(N, idx, vec))
                            for idx, vec in targets]
            mesh.weights = [0.0] * n_t
            mesh.extras = {"targetNames": list(ct.labels)}
        gl.meshes.append(mesh)
        gl.nodes.append(g.Node(name=inst.name, mesh=len(gl.meshes) - 1))
        node = len(gl.nodes) - 1
        gl.nodes[inner[inst.parent]].children.append(node)
        if n_t:
            channel(node, "weights", frames.weights[id(inst.coordinate)].reshape(-1), "SCALAR")
    if anim.channels:
        gl.animations.append(anim)
    gl.buffers.append(g.Buffer(byteLength=len(blob.data)))
    gl.extras = {"frames": T, "frame_rate": frames.frame_rate}
    return gl, bytes(blob.data)


def export_glb(frames, *, name: str = "fbacodec") -> bytes:
    """The .glb bytes of a :class:`~fbacodec.models.deform.Frames`."""
    gl, data = gltf_document(frames, name=name)
    gl.set_binary_blob(data)
    return b"".join(gl.save_to_bytes())
