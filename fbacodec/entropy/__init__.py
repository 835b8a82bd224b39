"""Entropy coding shared by the FBA stream and BIFS predictive MF fields."""

from .sac import (MAX_FREQUENCY, Q1, Q2, Q3, TOP, Model, SacDecoder, SacEncoder)

__all__ = ["Model", "SacEncoder", "SacDecoder", "TOP", "Q1", "Q2", "Q3", "MAX_FREQUENCY"]
