"""The command line starts light: importing it loads neither numpy nor any codec (they load
when a command needs them), so every command's start-up stays near the interpreter's."""

from __future__ import annotations

import subprocess
import sys


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint(' '.join(sys.modules))"],
                         capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_cli_import_loads_no_numpy_and_no_codec():
    mods = _modules_after("import fbacodec.cli")
    heavy = {"numpy", "bitarray", "trimesh", "matplotlib", "pygltflib", "fbacodec.fba.decoder",
             "fbacodec.bifs.codec", "fbacodec.scene.bt", "fbacodec.models.defaults"}
    assert not (mods & heavy), sorted(mods & heavy)


def test_package_import_is_lazy():
    mods = _modules_after("import fbacodec\nfbacodec.__all__")
    assert "numpy" not in mods and "fbacodec.api" not in mods
