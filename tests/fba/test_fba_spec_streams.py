"""Streams written field by field from the text of fba-stream.md (§3, §4, §6.4, §7) with the bare
bit writer and arithmetic coder, independently of fbacodec.fba.encoder, then decoded."""

from __future__ import annotations

from fbacodec.bits import BitWriter
from fbacodec.entropy.sac import Model, SacEncoder
from fbacodec.fba import decode_fba, encode_fba, FbaEncoderOptions
from fbacodec.animation import Animation

from fba_checks import check_bits

# §7.2 group 2 = BAP 4, 6, 10, 14 (coding order); group 19 = 181..186
BAP_GROUP_SIZES = [3, 4, 4, 6, 6, 5, 5, 7, 7, 12, 15, 18, 18, 12, 16, 16, 13, 13, 6, 22, 22, 22,
                   22, 22]


def end(w):
    k = 8 - w.pos % 8
    w.write((1 << (k - 1)) - 1, k)
    w.write(0x000001B1, 32)
    return w.getvalue()


def bap_table(w, masked_t):
    """§7.1 table: per group, marker at j % 4 == 0, 5 bits per masked BAP (masked_t: {(g, j): t})."""
    for g, n in enumerate(BAP_GROUP_SIZES, 1):
        for j in range(n):
            if j % 4 == 0:
                w.write(1, 1)
            if (g, j) in masked_t:
                w.write(masked_t[(g, j)], 5)


def test_body_stream_from_the_spec_text():
    # BAP 10 (l_knee_flexion, group 2 position 2, BQP 170) and BAP 182 (group 19 position 1,
    # BQP 2) at bap_quant 2 (bap_pred_scale 2): steps 340 and 4
    w = BitWriter()
    w.write(0x000001BA, 32)
    w.write(1, 1); w.write(2, 2)                      # intra, BAP only
    w.write(1, 1); w.write(15, 8); w.write(0, 4); w.write(0, 1)    # 15 fps
    w.write(0, 1); w.write(0, 1)                      # no time code, no skip
    w.write(2, 5)                                     # bap_quant index 2
    for g in range(1, len(BAP_GROUP_SIZES) + 1):
        w.write(1, 1)
        if g == 2:
            w.write(1, 2); w.write(0b0010, 4)         # mask type 1: only the third (BAP 10)
        elif g == 19:
            w.write(1, 2); w.write(0b010000, 6)       # BAP 182
        else:
            w.write(0, 2)
    w.write(0, 1); w.write(0, 1)                      # gender, coding_type
    w.write(0b1111, 4)
    # t: BAP 10 intra max 2 -> 120 // 2 = 60 levels, min 1 -> 30; inter 1/1 -> 30
    #    BAP 182 intra 31/31 -> 930; inter 31/31 -> 930
    for tt in ({(2, 2): 2, (19, 1): 31}, {(2, 2): 1, (19, 1): 31}, {(2, 2): 1, (19, 1): 31},
               {(2, 2): 1, (19, 1): 31}):
        bap_table(w, tt)
    enc = SacEncoder(w)
    enc.start()                                       # intra: BAP 10 then BAP 182 (group order)
    enc.encode(40 + 30, Model(60 + 30 + 1, False))    # level 40 -> 13600
    enc.encode(-900 + 930, Model(2 * 930 + 1, False))  # level -900 -> -3600
    enc.flush()
    w.write(0, 1); w.write(2, 2); w.write(0, 1)       # P plane
    enc.start()
    enc.encode(-5 + 30, Model(61, True))              # +(-5) levels -> 13600 - 1700
    enc.encode(7 + 930, Model(1861, True))            # +7 -> -3600 + 28
    enc.flush()
    data = end(w)
    dec = decode_fba(data)
    body = dec.animation.body
    assert dec.frame_rate == 15.0 and dec.planes[0].bap_quant == 2
    assert body.values[:, 9].tolist() == [13600, 11900]
    assert body.values[:, 181].tolist() == [-3600, -3572]
    assert body.mask.sum(axis=1).tolist() == [2, 2]
    # and our encoder reproduces these values from the same source (different but valid bits)
    again = decode_fba(encode_fba(Animation(body=body), FbaEncoderOptions(bap_quant=2)).data)
    assert again.animation.body.equals(body)


def test_viseme_and_expression_segments_from_the_spec_text():
    # FAP 1 + FAP 2 only (group 1 mask type 3), fap_quant 2: B = (63 + 1) // 2 = 32
    w = BitWriter()
    w.write(0x000001BA, 32)
    w.write(1, 1); w.write(1, 2)
    w.write(0, 1); w.write(0, 1); w.write(0, 1)       # no rate, no time code, no skip
    w.write(2, 5)                                     # fap_quant
    w.write(1, 1); w.write(3, 2)                      # group 1: all
    for _ in range(9):
        w.write(1, 1); w.write(0, 2)
    w.write(0, 1); w.write(0, 1); w.write(0, 4)       # gender, coding_type, no tables
    # (no table bits at all: flags 0)
    enc = SacEncoder(w)
    enc.start()                                       # viseme: select1, select2, blend
    enc.encode(7, Model(15, False)); enc.encode(3, Model(15, False)); enc.encode(20, Model(33, False))
    enc.flush()
    w.write(1, 1)                                     # viseme_def
    enc.start()                                       # expression: sel1, int1, sel2, int2
    enc.encode(4, Model(7, False)); enc.encode(31, Model(33, False))
    enc.encode(6, Model(7, False)); enc.encode(5, Model(33, False))
    enc.flush()
    w.write(0, 1); w.write(1, 1)                      # init_face, expression_def
    enc.start(); enc.flush()                          # empty low-level segment
    # P plane: select1 +2, select2 -3, blend -4 levels; expression sel1 -4, int1 +1, sel2 0, int2 0
    w.write(0, 1); w.write(1, 2); w.write(0, 1)
    vis = [Model(29, True), Model(29, True), Model(65, True)]
    exp = [Model(13, True), Model(65, True), Model(13, True), Model(65, True)]
    enc.start()
    enc.encode(2 + 14, vis[0]); enc.encode(-3 + 14, vis[1]); enc.encode(-4 + 32, vis[2])
    enc.flush()
    w.write(0, 1)
    enc.start()
    enc.encode(-4 + 6, exp[0]); enc.encode(1 + 32, exp[1]); enc.encode(6, exp[2])
    enc.encode(32, exp[3])
    enc.flush()
    w.write(1, 1); w.write(0, 1)
    enc.start(); enc.flush()
    data = end(w)
    dec = decode_fba(data)
    face = dec.animation.face
    assert face.viseme.tolist() == [[7, 3, 40, 1], [9, 0, 32, 0]]
    assert face.expression.tolist() == [[4, 62, 6, 10, 0, 1], [0, 64, 6, 10, 1, 0]]
    assert dec.frame_rate == 30.0                     # never sent: the §3.2 default
    # FAP 1/2 segments and their flag bits are group 1; the empty low-level segment's 2 bits
    # are header bits
    p0, p1 = dec.planes
    assert set(p1.bits) == {"header", "fap_group_1", "fap_header"} and p1.bits["fap_header"] == 2
    assert p0.bits["fap_header"] == 5 + 30 + 2 + 4 + 2
    check_bits(dec, data)


def test_face_and_body_share_one_temporal_header():
    # paramset 3: one temporal header (the face one), FAP part then BAP part, no alignment
    w = BitWriter()
    w.write(0x000001BA, 32)
    w.write(1, 1); w.write(3, 2)
    w.write(1, 1); w.write(25, 8); w.write(8, 4); w.write(0, 1)    # 25.5 fps
    w.write(0, 1); w.write(1, 1); w.write(3, 4)       # skip 3 frames
    # face: fap_quant 1, group 7 all (head rotation), tables i_max/i_min only
    w.write(1, 5)
    for g in range(1, 11):
        w.write(1, 1); w.write(3 if g == 7 else 0, 2)
    w.write(0, 1); w.write(0, 1); w.write(0b1100, 4)
    for _table in range(2):
        for grp in (16, 12, 8, 4, 5, 3, 10, 4, 4):   # groups 2..10
            for j in range(grp):
                if j % 4 == 0:
                    w.write(1, 1)
                if grp == 3:
                    w.write(1, 5)                     # t = 1 -> 60 levels
    enc = SacEncoder(w)
    enc.start()
    for level in (10, -20, 60):                       # head_pitch/yaw/roll, QP 170
        enc.encode(level + 60, Model(121, False))
    enc.flush()
    # body: bap_quant 1, group 1 all (3 BAPs), no tables: BAP ranges 0/0 -> one-symbol models
    w.write(1, 5)
    for g in range(1, 25):
        w.write(1, 1); w.write(3 if g == 1 else 0, 2)
    w.write(0, 1); w.write(0, 1); w.write(0, 4)
    enc.start()
    for _ in range(3):
        enc.encode(0, Model(1, False))
    enc.flush()
    data = end(w)
    dec = decode_fba(data)
    assert dec.frame_rate == 25.5
    assert dec.animation.face.nframes == 4 and dec.planes[0].skip == 3
    assert dec.animation.face.values[0, 47:50].tolist() == [1700, -3400, 10200]
    assert dec.animation.body.mask[0, :3].all() and not dec.animation.body.values.any()
