"""scene.compare: what ``names=False`` ignores (what a bitstream without useNames does not carry)."""

from __future__ import annotations

from fbacodec.scene.bt import read_bt
from fbacodec.scene.compare import diff

# two PROTOs and instances of each; GPAC's dumps call both PROTOs "Proto0" (suite:
# bifs-proto-multiple_dec.bt), our decoder Proto0 and Proto1
SCENE = """PROTO {a} [ exposedField SFFloat w 1 ] {{ Shape {{ geometry Circle {{ radius IS w }} }} }}
PROTO {b} [ exposedField SFVec2f t 0 0 ] {{ Transform2D {{ translation IS t }} }}
Group {{ children [ {a} {{ w 2 }} {b} {{ t 1 1 }} {i} {{ }} ] }}
"""


def _doc(a, b, i):
    return read_bt(SCENE.format(a=a, b=b, i=i)).stream


def test_proto_names_are_not_compared_without_names():
    ours = _doc("Proto0", "Proto1", "Proto1")
    gpac = _doc("P", "Q", "Q")
    assert diff(ours, gpac, names=False) is None
    assert "Proto0 != P" in diff(ours, gpac, names=True)


def test_proto_instances_compare_by_proto_id():
    ours = _doc("Proto0", "Proto1", "Proto1")
    other = _doc("Proto0", "Proto1", "Proto0")        # the third instance is of the first PROTO
    d = diff(ours, other, names=False)
    assert d is not None and "instance of PROTO" in d and "ID 2" in d
