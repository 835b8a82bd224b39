"""fbacodec: MPEG-4 Face and Body Animation codec (FBA streams, BIFS scenes, .fap/.bap files)."""

__version__ = "0.1.0"
