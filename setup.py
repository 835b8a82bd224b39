"""Build of the optional compiled core (issue 10): the FBA codec's, the .fap/.bap text passes' and
the BIFS predictive MF fields'.  Metadata lives in pyproject.toml.

The C extension is ``optional``: without a compiler (or with a failing build) pip installs the
pure-Python package, which is the reference implementation; ``fbacodec --version`` says which
path is active.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "fbacodec.fba._fbacore",
            sources=["fbacodec/fba/_fbacore.c"],
            depends=["fbacodec/entropy/sac_core.h"],
            extra_compile_args=["-O3"],
            optional=True,
        ),
        Extension(
            "fbacodec._textcore",
            sources=["fbacodec/formats/_textcore.c"],
            extra_compile_args=["-O3"],
            optional=True,
        ),
        Extension(
            "fbacodec.bifs._pmfcore",
            sources=["fbacodec/bifs/_pmfcore.c"],
            depends=["fbacodec/entropy/sac_core.h"],
            extra_compile_args=["-O3"],
            optional=True,
        ),
    ],
)
