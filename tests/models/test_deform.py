"""The deformation engine against hand-computed numbers: every decision of deformation.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fbacodec.animation import Animation, BapTrack, FapTrack
from fbacodec.errors import ModelError
from fbacodec.models.deform import Deformer, interval_weights, key_weights
from fbacodec.scene.model import Node

from test_deform_scenes import face_scene, fdm, fdt, probe_body, tables

SQ2 = math.sqrt(2.0)


def faps(frames: list[dict[int, int]]) -> Animation:
    tr = FapTrack.empty(len(frames))
    for i, fr in enumerate(frames):
        for k, v in fr.items():
            tr.mask[i, k - 1] = True
            tr.values[i, k - 1] = v
    return Animation(face=tr)


def baps(frames: list[dict[int, int]]) -> Animation:
    tr = BapTrack.empty(len(frames))
    for i, fr in enumerate(frames):
        for k, v in fr.items():
            tr.mask[i, k - 1] = True
            tr.values[i, k - 1] = v
    return Animation(body=tr)


def local(stream, shape, anim):
    d = Deformer(stream)
    f = d.evaluate(anim)
    return f.local_points(shape.fields["geometry"].fields["coord"]), d, f


# --- FaceDefMesh trajectories (deformation.md §2) ------------------------------------------------

def test_spec_example_negative_side_and_single_interval():
    # borders [-1000, 0, 1000], F = -500, D[1] = (0, 1, 0), FAPU = 1: P' = P + 500 (0, 1, 0)
    assert interval_weights([-1000, 0, 1000], [-500]).tolist() == [[500.0, 0.0]]
    # a single interval [-1000, 1000]: strictly linear, -500 (0, 1, 0)
    assert interval_weights([-1000, 1000], [-500]).tolist() == [[-500.0]]
    assert interval_weights([0, 1000], [-300, 0, 2500]).tolist() == [[-300.0], [0.0], [2500.0]]


def test_several_intervals_both_sides_and_extrapolation():
    b = [-300, -100, 0, 100, 300]
    w = interval_weights(b, [250, 400, 0, -50, -250, -1000, 100, -100])
    assert w.tolist() == [
        [0, 0, 100, 150],        # 250: all of [0,100], 150 of [100,300]
        [0, 0, 100, 300],        # beyond I_K: the last interval extrapolates (400 - 100)
        [0, 0, 0, 0],            # neutral
        [0, 50, 0, 0],           # -50: 50 of [-100, 0]
        [150, 100, 0, 0],        # -250: all of [-100,0], 150 of [-300,-100]
        [900, 100, 0, 0],        # below I_1: the first interval extrapolates (-100 - -1000)
        [0, 0, 100, 0],          # on a border
        [0, 100, 0, 0]]


def test_face_def_mesh_positions_with_fapu():
    # FAP 6 (stretch_l_cornerlip, MW = 2) and FAP 4 (lower_t_midlip, MNS = 1) on one vertex
    pts = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    spec = lambda s, t: [  # noqa: E731
        tables(6, [fdm(s, [-100, 0, 200], [0, 2],       # vertex-major: v0 (neg, pos), v2 (neg, pos)
                       [(-1, 0, 0), (1, 0, 0), (0, 0, 0), (0, 0, 1)])]),
        tables(4, [fdm(s, [0, 50], [0], [(0, -2, 0)])])]
    sc, shape, _ = face_scene(pts, spec)
    p, _, _ = local(sc, shape, faps([{6: 150}, {6: -40, 4: 30}, {}]))
    # frame 0: vertex 0: MW * 150 * (1, 0, 0) = (300, 0, 0); vertex 2: MW * 150 * (0,0,1)
    np.testing.assert_array_equal(p[0], [[300, 0, 0], [1, 0, 0], [0, 1, 300]])
    # frame 1: vertex 0: MW * 40 * (-1, 0, 0) + MNS * 30 * (0, -2, 0) (tables add up)
    np.testing.assert_array_equal(p[1], [[-80, -60, 0], [1, 0, 0], [0, 1, 0]])
    # FAP = 0: exactly the neutral mesh
    np.testing.assert_array_equal(p[2], np.array(pts, dtype=float))


def test_high_level_fap_viseme_blend_and_expression():
    pts = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    spec = lambda s, t: [  # noqa: E731
        tables(1, [fdm(s, [0, 63], [0], [(1, 0, 0)])], select=3),
        tables(1, [fdm(s, [0, 63], [1], [(0, 1, 0)])], select=5),
        tables(2, [fdm(s, [0, 63], [2], [(0, 0, 1)])], select=4)]
    sc, shape, _ = face_scene(pts, spec)
    tr = FapTrack.empty(2)
    tr.mask[:, :2] = True
    tr.viseme[0] = (3, 5, 21, 0)            # select1 = 3 at blend 21, select2 = 5 at 63 - 21
    tr.expression[0] = (4, 10, 0, 0, 0, 0)
    tr.expression[1] = (1, 50, 4, 7, 0, 0)  # expression 4 as the second one
    p, _, _ = local(sc, shape, Animation(face=tr))
    np.testing.assert_array_equal(p[0], [[21, 0, 0], [1, 42, 0], [0, 1, 10]])
    np.testing.assert_array_equal(p[1], [[0, 0, 0], [1, 0, 0], [0, 1, 7]])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-400, 400), min_size=2, max_size=5, unique=True),
       st.integers(-2000, 2000))
def test_trajectory_is_continuous_and_piecewise_linear(raw, f):
    b = sorted(set(raw) | {0})
    if len(b) < 3:
        b = sorted(set(b) | {min(b) - 10})
    w = interval_weights(b, [f, f + 1])
    # one step of the FAP moves by exactly one unit of the interval it is in (linearity)
    step = w[1] - w[0]
    assert np.count_nonzero(step) == 1 and abs(step.sum()) == 1.0
    if b[0] < 0 < b[-1]:
        assert (w >= 0).all()          # both sides: every weight is a covered length


def test_one_sided_borders_extrapolate_through_zero():
    # decision: no interval below 0 -> F < 0 runs the first interval backwards (continuous)
    assert interval_weights([0, 100, 300], [-50, 150]).tolist() == [[-50, 0], [100, 50]]
    assert interval_weights([-300, -100, 0], [50, -150]).tolist() == [[0, -50], [50, 100]]


# --- model errors ---------------------------------------------------------------------------------

@pytest.mark.parametrize("spec, where", [
    (lambda s, t: [tables(3, [fdm(s, [-10, 5, 10], [0], [(0, 1, 0)] * 2)])], "intervalBorders"),
    (lambda s, t: [tables(3, [fdm(s, [0, 10, 5], [0], [(0, 1, 0)] * 2)])], "intervalBorders"),
    (lambda s, t: [tables(3, [fdm(s, [-10, 0, 10], [0, 1], [(0, 1, 0)] * 3)])], "displacements"),
    (lambda s, t: [tables(3, [fdm(s, [0, 10], [7], [(0, 1, 0)])])], "coordIndex"),
    (lambda s, t: [tables(48, [], [fdt(t, 4, rotation=(1, 0, 0, 1))])], "fieldId"),
    (lambda s, t: [tables(3, [fdm(t, [0, 10], [0], [(0, 1, 0)])])], "faceSceneGraphNode"),
])
def test_bad_face_tables_name_node_and_field(spec, where):
    sc, _, _ = face_scene([(0, 0, 0), (1, 0, 0), (0, 1, 0)], spec)
    with pytest.raises(ModelError) as e:
        Deformer(sc)
    assert e.value.field == where and "FaceDefTables(fapID" in str(e.value)


def test_missing_feature_point_is_named():
    from test_deform_scenes import feature_point_list
    sc, _, _ = face_scene([(0, 0, 0), (1, 0, 0), (0, 1, 0)],
                          lambda s, t: [tables(3, [fdm(s, [0, 10], [0], [(0, 1, 0)])])],
                          fp=feature_point_list(drop=("8.3",)))
    with pytest.raises(ModelError, match=r"point\(s\) 8\.3, 8\.4, 9\.15 missing") as e:
        Deformer(sc)
    assert e.value.node == "FDP.featurePointsCoord"


# --- FaceDefTransform (deformation.md §3) -------------------------------------------------------

def test_transform_rotation_order_increasing_fap_number():
    a, b = 0.1, 0.2                 # FAP 48 = 10000 AU about X, FAP 49 = 20000 AU about Y
    spec = lambda s, t: [  # noqa: E731
        tables(49, [], [fdt(t, 1, rotation=(0, 1, 0, 1))]),   # listed first on purpose
        tables(48, [], [fdt(t, 1, rotation=(1, 0, 0, 1))])]
    sc, shape, t = face_scene([(0, 0, 1), (0, 0, 0), (0, 0, 0)], spec)
    d = Deformer(sc)
    f = d.evaluate(faps([{48: 10000, 49: 20000}]))
    w = f.world_points(0)[0, 0]
    # R = R48 * R49: the Y rotation (the higher FAP) acts first on (0, 0, 1)
    np.testing.assert_allclose(w, [math.sin(b), -math.cos(b) * math.sin(a),
                                   math.cos(b) * math.cos(a)], atol=1e-15)


def test_transform_rotation_about_center_on_neutral_rotation():
    spec = lambda s, t: [tables(50, [], [fdt(t, 1, rotation=(0, 0, 1, 2))])]  # noqa: E731
    # neutral rotation 90 deg about Z, centre (1, 0, 0); FAP 50 = 10000 AU x 2 = 0.2 rad
    sc, shape, t = face_scene([(2, 0, 0), (1, 0, 0), (1, 0, 0)], spec, transform_fields={
        "rotation": (0.0, 0.0, 1.0, math.pi / 2), "center": (1.0, 0.0, 0.0)})
    f = Deformer(sc).evaluate(faps([{50: 10000}, {}]))
    ang = math.pi / 2 + 0.2
    np.testing.assert_allclose(f.world_points(0)[0, 0], [1 + math.cos(ang), math.sin(ang), 0],
                               atol=1e-15)
    np.testing.assert_allclose(f.world_points(0)[1, 0], [1, 1, 0], atol=1e-15)


def test_transform_scale_multiplies_and_translation_adds():
    spec = lambda s, t: [  # noqa: E731
        tables(27, [], [fdt(t, 2, scale=(1, 0, 0)), fdt(t, 3, translation=(0, 0, 1))]),
        tables(29, [], [fdt(t, 2, scale=(1, 0.5, 0)), fdt(t, 3, translation=(0, 2, 0))])]
    sc, shape, t = face_scene([(1, 1, 1), (0, 0, 0), (0, 0, 0)], spec,
                              transform_fields={"scale": (2.0, 2.0, 2.0)})
    f = Deformer(sc).evaluate(faps([{27: 1, 29: 2}]))
    # scale: 2 * (2 + 1*1)/2 * (2 + 2*1)/2 = 6 in x; 2 * (2 + 2*0.5)/2 = 3 in y; 2 in z
    # translation: 1 * (0, 0, 1) + 2 * (0, 2, 0)   (ES = IRISD = 1)
    np.testing.assert_allclose(f.world_points(0)[0, 0], [6, 3 + 4, 2 + 1])


# --- BodyDefTable (deformation.md §4) ------------------------------------------------------------

KEYS = np.array([[0, 0], [100, 0], [0, 100]])


def test_paper_interpolation_on_a_key_n2_is_the_key():
    w = key_weights(KEYS, 2, [[100, 0]])
    np.testing.assert_array_equal(w, [[0, 1, 0]])


def test_paper_interpolation_on_a_key_n3_is_not_the_key():
    w = key_weights(KEYS, 3, [[100, 0]])
    # d = (100, 0, 100 sqrt 2); f = (1 - d/D)/2
    np.testing.assert_allclose(w, [[(2 - SQ2) / 2, 0.5, (SQ2 - 1) / 2]], rtol=1e-14)


def test_paper_interpolation_between_keys_and_ties():
    w = key_weights(KEYS, 2, [[30, 0]])
    np.testing.assert_allclose(w, [[1 - 30 / 100, 1 - 70 / 100, 0]])      # d = 30, 70; D = 100
    keys = np.array([[0, 0], [10, 0], [-10, 0], [0, 10]])
    w = key_weights(keys, 3, [[0, 0]])       # rows 1, 2, 3 tie at 10: rows 1 and 2 are taken
    np.testing.assert_allclose(w, [[0.5, 0.25, 0.25, 0.0]])


def test_paper_interpolation_zero_distance_sum():
    keys = np.array([[5, 5], [5, 5], [0, 0]])
    np.testing.assert_allclose(key_weights(keys, 2, [[5, 5]]), [[0.5, 0.5, 0]])


def test_inverse_distance_option_is_exact_at_keys():
    np.testing.assert_array_equal(key_weights(KEYS, 3, [[100, 0]], "inverse-distance"),
                                  [[0, 1, 0]])
    w = key_weights(KEYS, 2, [[30, 0]], "inverse-distance")
    np.testing.assert_allclose(w, [[(1 / 900) / (1 / 900 + 1 / 4900),
                                    (1 / 4900) / (1 / 900 + 1 / 4900), 0]])


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.integers(-9, 9), st.integers(-9, 9)), min_size=3, max_size=6),
       st.integers(-9, 9), st.integers(-9, 9), st.integers(2, 6))
def test_key_weights_sum_to_one(keys, x, y, n):
    keys = np.array(keys)
    n = min(n, len(keys))
    for mode in ("paper", "inverse-distance"):
        w = key_weights(keys, n, [[x, y]], mode)
        assert abs(w.sum() - 1.0) < 1e-12 and (w >= -1e-15).all()
        assert np.count_nonzero(w) <= n


def _table(name, bap_ids, vertex_ids, combos, disp, n):
    return Node("BodyDefTable", {"bodySceneGraphNodeName": name, "bapIDs": bap_ids,
                                 "vertexIds": vertex_ids, "bapCombinations": combos,
                                 "displacements": disp, "numInterpolateKeys": n})


def test_body_tables_add_up_on_a_vertex_in_the_local_frame():
    def spec(nodes):
        return [
            _table("P_l_elbow_SKIN", [38], [0, 1], [0, 100000],
                   [(0, 0, 0), (0, 0, 0), (0, 0, 1), (0, 1, 0)], 2),
            _table("P_l_elbow", [32], [1], [0, 50000], [(0, 0, 0), (1, 0, 0)], 2)]
    sc, nodes = probe_body(["HumanoidRoot", "l_shoulder", "l_elbow"], tables_spec=spec)
    d = Deformer(sc)
    coord = nodes["l_elbow"].fields["children"][0].fields["geometry"].fields["coord"]
    f = d.evaluate(baps([{38: 25000, 32: 10000}]))
    p = f.local_points(coord)[0] - np.asarray(coord.fields["point"])
    # table 1 at 1/4 of the way to its key: f = (0.75, 0.25); table 2 at 1/5: (0.8, 0.2)
    np.testing.assert_allclose(p[:2], [[0, 0, 0.25], [0.2, 0.25, 0]], atol=1e-15)


@pytest.mark.parametrize("change, field", [
    (lambda t: t.fields.update(bodySceneGraphNodeName="NOPE"), "bodySceneGraphNodeName"),
    (lambda t: t.fields.update(vertexIds=[0, 9]), "vertexIds"),
    (lambda t: t.fields.update(displacements=[(0, 0, 0)]), "displacements"),
    (lambda t: t.fields.update(bapIDs=[38, 39], bapCombinations=[0, 1, 2]), "bapCombinations"),
    (lambda t: t.fields.update(numInterpolateKeys=3), "numInterpolateKeys"),
    (lambda t: t.fields.update(bapIDs=[300]), "bapIDs"),
])
def test_bad_body_tables(change, field):
    def spec(nodes):
        t = _table("P_l_elbow_SKIN", [38], [0], [0, 100], [(0, 0, 0), (0, 1, 0)], 2)
        change(t)
        return [t]
    sc, _ = probe_body(["HumanoidRoot", "l_elbow"], tables_spec=spec)
    with pytest.raises(ModelError) as e:
        Deformer(sc)
    assert e.value.field == field and "BodyDefTable[0]" in str(e.value)


# --- joints (models.md §3.2/3.3) ------------------------------------------------------------------

def _probe_motion(joint, bap, value, signs="greta"):
    sc, nodes = probe_body()
    d = Deformer(sc, bap_signs=signs)
    f = d.evaluate(baps([{bap: value}, {}]))
    inst = next(i for i, m in enumerate(d.instances) if m.shape.name == f"P_{joint}")
    w = f.world_points(inst)
    return w[0, 0] - w[1, 0]


# (BAP, joint, expected sign of the probe motion along x, y or z) for a hanging probe 0.1 below
# the joint centre, a positive value (models.md §3.3 consequences table)
HANGING = [
    (4, "l_hip", 2, -1),             # hip flexion +: limb swings backward (-z)
    (5, "r_hip", 2, -1),
    (32, "l_shoulder", 2, -1),       # shoulder flexion +: backward
    (38, "l_elbow", 2, -1),          # elbow flexion +: forearm backward (a bend is negative)
    (39, "r_elbow", 2, -1),
    (10, "l_knee", 2, -1),           # knee flexion +: shank backward (a normal bend)
    (6, "l_hip", 0, +1),             # abduct +: left limb outward (+x)
    (7, "r_hip", 0, +1),             # right limb inward (+x): right abduction is negative
    (34, "l_shoulder", 0, +1),
    (35, "r_shoulder", 0, +1),
]


@pytest.mark.parametrize("bap, joint, axis, sign", HANGING)
def test_bap_sign_on_a_hanging_limb(bap, joint, axis, sign):
    m = _probe_motion(joint, bap, 20000)
    assert np.sign(m[axis]) == sign and abs(m[axis]) > 0.01
    mv = _probe_motion(joint, bap, 20000, "visage")
    if bap in (4, 5, 32, 38, 39, 10):      # visage: flexion about -X
        assert np.sign(mv[axis]) == -sign
    else:                                   # abduct agrees in both
        assert np.sign(mv[axis]) == sign


def test_upward_probe_tilt_torsion_roll():
    # a probe above the joint (a spine / head segment): tilt bends forward, torsion turns the
    # front to the left, roll leans the top to the right
    sc, nodes = probe_body(["HumanoidRoot", "vl5", "skullbase"], probe=(0.0, 0.1, 0.05))
    d = Deformer(sc)
    f = d.evaluate(baps([{50: 20000}, {49: 20000}, {48: 20000}, {}]))
    inst = next(i for i, m in enumerate(d.instances) if m.shape.name == "P_skullbase")
    w = f.world_points(inst)[:, 0]
    assert w[0, 2] - w[3, 2] > 0.01 and w[0, 1] < w[3, 1]     # tilt X: top forward (+z)
    assert w[1, 0] - w[3, 0] > 0.005                          # torsion Y: front (+z) to +x
    assert w[2, 0] - w[3, 0] < -0.01                          # roll Z: top to -x


def test_joint_rotation_order_z_y_x():
    a, b = 0.3, 0.2                  # shoulder flexion (X) and abduct (Z)
    sc, _ = probe_body(["HumanoidRoot", "l_shoulder"], probe=(0.0, -1.0, 0.0))
    d = Deformer(sc)
    f = d.evaluate(baps([{32: 30000, 34: 20000}]))
    c = np.array([0.2029, 1.4376, -0.0387])
    got = f.world_points(1)[0, 0] - c
    # Rz(b) Rx(a) (0, -1, 0): (cos a sin b, -cos a cos b, -sin a)
    np.testing.assert_allclose(got, [math.cos(a) * math.sin(b), -math.cos(a) * math.cos(b),
                                     -math.sin(a)], atol=1e-12)


def test_every_rotation_bap_turns_its_joint_about_its_axis():
    from fbacodec.models.deform.body import bap_joint_axes
    from fbacodec.models.deform.rotation import axis_matrix
    sc, nodes = probe_body()
    d = Deformer(sc)
    table = bap_joint_axes()
    assert len(table) == 183           # BAPs 1-180 and 184-186
    frames = [{bap: 12345} for bap in sorted(table)]
    f = d.evaluate(baps(frames))
    gi = {id(g.node): i for i, g in enumerate(d.graph)}
    for t, bap in enumerate(sorted(table)):
        joint, axis, sign = table[bap]
        assert sign == 1.0
        r = f.rotations[gi[id(nodes[joint])]][t]
        np.testing.assert_allclose(r, axis_matrix(axis, 0.12345), atol=1e-15)


def test_humanoid_root_translation_in_millimetres():
    sc, nodes = probe_body(["HumanoidRoot"])
    d = Deformer(sc)
    f = d.evaluate(baps([{181: 100, 182: -20, 183: 5}]))
    gi = next(i for i, g in enumerate(d.graph) if g.node is nodes["HumanoidRoot"])
    # vertical +Y, lateral +X, frontal +Z, 1 unit = 1 mm = 1e-3 model units (metres)
    np.testing.assert_allclose(f.translations[gi][0], [-0.02, 0.1, 0.005], rtol=1e-15)
