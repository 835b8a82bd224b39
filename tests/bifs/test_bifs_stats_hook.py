"""The BIFS decoder's public statistics hook (``collect_stats``): node spans, per-field
quantised/raw bits and predictive fields, measured by the decoder itself."""

from __future__ import annotations

from paths import TESTVECTORS

from fbacodec.bifs import BifsDecoder, decode_bifs_config
from fbacodec.containers.bifsfile import read_bifs_file

VECTORS = TESTVECTORS / "bifs"


def _decode(name):
    oti, dsi, _ts, aus = read_bifs_file((VECTORS / name).read_bytes())
    dec = BifsDecoder(decode_bifs_config(dsi, oti), collect_stats=True)
    out = [dec.decode_au(data, t) for t, data, _rap in aus]
    return dec.stats, out, aus


def test_node_spans_and_field_coding():
    st, out, aus = _decode("face_quantised.bifs")
    assert st.node_spans, "every decoded node has a span"
    au_bits = 8 * len(aus[0][1])
    for k, typ, a, b in st.node_spans:
        assert 0 <= k < len(aus) and 0 <= a < b <= 8 * len(aus[k][1]) and typ
    root = [s for s in st.node_spans if s[0] == 0 and s[2] == min(x[2] for x in st.node_spans
                                                                   if x[0] == 0)]
    assert root[0][1] == out[0].commands[0].root.type
    assert root[0][3] - root[0][2] <= au_bits
    # per-field quantised + raw bits sum to the collector's totals (predictive: none here)
    assert sum(q for q, _ in st.field_coding.values()) == st.quantised_bits
    assert sum(r for _, r in st.field_coding.values()) == st.raw_bits
    assert st.quantised_bits > 0 and not st.predictive_fields


def test_predictive_fields_recorded():
    st, out, _ = _decode("pmf_intra2.bifs")
    assert st.predictive_fields
    for d in st.predictive_fields.values():
        assert d["fields"] >= 1 and d["values"] >= 1 and d["bits"] > 0
        assert set(d["intra_modes"]) == {"2"}, d          # the vector's intraMode
        assert sum(d["intra_modes"].values()) == d["fields"]
    # predictive values are arithmetic-coded, not counted as quantised SF values
    assert st.predictive_quantised_bits == 0
    assert sum(d["bits"] for d in st.predictive_fields.values()) <= st.total_bits
