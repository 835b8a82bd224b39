"""``fbacodec stats`` over GPAC's BIFS suite (issue 9, item 3): every node type of a scene has its
own group, and every group sums to the stream's bits (the node-type groups to the AU bits)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import warnings

import pytest

from paths import GPAC_SUITE

from fbacodec.containers.nhnt import read_nhnt
from fbacodec.errors import UnsupportedError
from fbacodec.scene.stats import GROUPS, bifs_stats, check_groups

pytestmark = pytest.mark.skipif(not (GPAC_SUITE / "manifest.json").is_file(),
                                reason=f"GPAC suite not found in {GPAC_SUITE}")

# what the decoder refuses (nothing since XReplace and the PROTO commands are decoded)
REFUSED: set[str] = set()


def _scenes():
    if not (GPAC_SUITE / "manifest.json").is_file():
        return []
    return json.loads((GPAC_SUITE / "manifest.json").read_text("utf-8"))["scenes"]


def _other_streams(name: str) -> bool:
    """Does the scene put nodes in another BIFS stream (``AT t IN es``)?  The manifest lists the
    node types of every stream; stats measure the main one."""
    text = (GPAC_SUITE / f"{name}.bt").read_bytes().decode("latin-1")
    return re.search(r"\bAT\s+\S+\s+IN\b", text) is not None


@pytest.fixture(scope="module")
def suite_stats():
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for e in _scenes():
            name = e["name"]
            enc = read_nhnt(GPAC_SUITE / name)
            for compat in (False, True):
                try:
                    out[name, compat] = bifs_stats(enc, gpac_compat=compat)
                except UnsupportedError as err:
                    out[name, compat] = err
    return out


def test_every_scene_measured_or_refused_by_name(suite_stats):
    refused = {n for (n, _), st in suite_stats.items() if isinstance(st, Exception)}
    assert refused == REFUSED
    for st in suite_stats.values():
        if isinstance(st, Exception):
            assert "not supported" in str(st)


def test_groups_sum_to_the_stream_bits(suite_stats):
    for (name, compat), st in suite_stats.items():
        if isinstance(st, Exception):
            continue
        check_groups(st)                      # each group sums to total_bits, no negative part
        assert set(GROUPS) <= set(st)
        au = sum(v for k, v in st["by_node_type"].items() if k != "(container)")
        assert au == st["access_unit_bits"] == sum(r["bits"] for r in st["access_units"]), \
            (name, compat)
        assert st["access_unit_bits"] == 8 * sum(
            e["media_bytes"] for e in _scenes() if e["name"] == name)


def test_every_node_type_has_its_group(suite_stats):
    checked = 0
    for e in _scenes():
        name = e["name"]
        st = suite_stats[name, False]
        if isinstance(st, Exception) or _other_streams(name):
            continue
        types = {k for k, v in st["by_node_type"].items() if not k.startswith("(") and v > 0}
        missing = set(e["node_types"]) - types
        assert not missing, (name, sorted(missing))
        checked += 1
    assert checked >= 180


def test_cli_stats_json_on_a_suite_scene(tmp_path):
    name = "bifs-2D-interactivity-keysensor"
    if not (GPAC_SUITE / f"{name}.nhnt").is_file():
        pytest.skip("scene not available")
    res = subprocess.run([sys.executable, "-m", "fbacodec", "stats",
                          str(GPAC_SUITE / f"{name}.nhnt"), "--json"],
                         capture_output=True, text=True, check=True)
    st = json.loads(res.stdout)
    check_groups(st)
    entry = next(e for e in _scenes() if e["name"] == name)
    assert set(entry["node_types"]) <= set(st["by_node_type"])
