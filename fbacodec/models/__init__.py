"""Model generators: deterministic synthetic face and body models as BIFS scenes.

``synthface.synthetic_face`` / ``synthface.synthetic_body`` build plausible FBA models (FDP with a
face mesh, feature points and deformation tables for every low-level FAP; BDP with segments and
BodyDefTables) with the scene model only.  They serve the benchmark, the test vectors and tests.
"""

from .synthetic import FEATURE_POINTS, synthetic_body, synthetic_face

__all__ = ["FEATURE_POINTS", "synthetic_face", "synthetic_body"]
