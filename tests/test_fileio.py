"""fbacodec.fileio.write_outputs, the one writer: a test per promise, through the API and the
CLI, as a hostile user would try them."""

from __future__ import annotations

import os
import stat

import pytest
from click.testing import CliRunner

from fbacodec import fileio
from fbacodec.cli import cli
from fbacodec.errors import OutputError
from fbacodec.fileio import write_outputs


def mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


@pytest.fixture
def umask022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_new_files_get_open_permissions(tmp_path, umask022):
    write_outputs([(tmp_path / "a.bin", b"x"), (tmp_path / "b.txt", "y")])
    assert mode(tmp_path / "a.bin") == mode(tmp_path / "b.txt") == 0o644
    (tmp_path / "touched").touch()
    assert mode(tmp_path / "touched") == 0o644
    os.umask(0o077)
    write_outputs([(tmp_path / "c.bin", b"x")])
    assert mode(tmp_path / "c.bin") == 0o600
    assert (tmp_path / "b.txt").read_text() == "y"


def test_existing_file_keeps_its_mode(tmp_path, umask022):
    p = tmp_path / "keep.fba"
    p.write_bytes(b"old")
    os.chmod(p, 0o640)
    write_outputs([(p, b"new")])
    assert p.read_bytes() == b"new" and mode(p) == 0o640


def test_all_or_nothing_when_one_target_is_a_directory(tmp_path):
    (tmp_path / "o.fap").write_text("old face")
    (tmp_path / "o.bap").mkdir()
    with pytest.raises(OutputError, match=r"o\.bap: is a directory"):
        write_outputs([(tmp_path / "o.fap", "new"), (tmp_path / "o.bap", "new")])
    assert (tmp_path / "o.fap").read_text() == "old face"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.bap", "o.fap"]


def test_rename_failure_restores_every_existing_target(tmp_path, monkeypatch):
    for n in ("x.nhnt", "x.media", "x.info"):
        (tmp_path / n).write_text("old " + n)
    real = os.replace
    calls = []

    def failing(src, dst):
        calls.append(dst)
        if len(calls) == 3:                       # the third rename fails
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(fileio.os, "replace", failing)
    with pytest.raises(OutputError, match=r"x\.info: cannot write \(No space left"):
        write_outputs([(tmp_path / n, "new") for n in ("x.nhnt", "x.media", "x.info")])
    monkeypatch.setattr(fileio.os, "replace", real)
    for n in ("x.nhnt", "x.media", "x.info"):     # the two renamed ones are put back
        assert (tmp_path / n).read_text() == "old " + n
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.info", "x.media", "x.nhnt"]


def test_rename_failure_removes_new_targets(tmp_path, monkeypatch):
    real = os.replace
    calls = []

    def failing(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(5, "I/O error")
        return real(src, dst)

    monkeypatch.setattr(fileio.os, "replace", failing)
    with pytest.raises(OutputError):
        write_outputs([(tmp_path / "a", b"1"), (tmp_path / "b", b"2")])
    assert list(tmp_path.iterdir()) == []


def test_output_may_not_be_an_input(tmp_path):
    p = tmp_path / "same.fap"
    p.write_text("data")
    with pytest.raises(OutputError, match="also an input"):
        write_outputs([(p, "x")], inputs=[p])
    link = tmp_path / "link.fap"
    link.symlink_to(p)
    with pytest.raises(OutputError, match="also an input"):
        write_outputs([(link, "x")], inputs=[p])
    assert p.read_text() == "data"


def test_same_output_twice_is_refused(tmp_path):
    with pytest.raises(OutputError, match="given twice"):
        write_outputs([(tmp_path / "a", "1"), (tmp_path / "." / "a", "2")])
    assert not (tmp_path / "a").exists()


def test_device_and_fifo_targets_are_refused(tmp_path):
    with pytest.raises(OutputError, match="not a regular file"):
        write_outputs([("/dev/null", b"x")])
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="not a regular file"):
        write_outputs([(fifo, b"x")])


def test_symlink_is_followed_like_open(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_outputs([(link, "new")])
    assert link.is_symlink() and target.read_text() == "new"


def test_errors_name_the_output_not_a_temporary_file(tmp_path, monkeypatch):
    with pytest.raises(OutputError, match=r"nowhere/x\.fba: directory .*nowhere does not exist"):
        write_outputs([(tmp_path / "nowhere" / "x.fba", b"")])

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(fileio.tempfile, "mkstemp", denied)
    with pytest.raises(OutputError) as ei:
        write_outputs([(tmp_path / "x.fba", b"")])
    assert str(ei.value) == f"{tmp_path / 'x.fba'}: cannot write (Permission denied)"
    assert ".tmp" not in str(ei.value)


# --- through the CLI ---------------------------------------------------------------------------

FAP = "2.1 t 25 2\n" + " ".join(["1"] * 3 + ["0"] * 65) + "\n0 1 2 3\n" \
      + " ".join(["1"] * 3 + ["0"] * 65) + "\n1 4 5 6\n"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_cli_encode_onto_its_input_is_refused(tmp_path):
    src = tmp_path / "same.fap"
    src.write_text(FAP)
    r = run("encode", src, "-o", src)
    assert r.exit_code == 1 and "also an input" in r.stderr and "Traceback" not in r.output
    assert src.read_text() == FAP


def test_cli_decode_pair_all_or_nothing(tmp_path):
    from fbacodec.animation import Animation, BapTrack, FapTrack
    from fbacodec.fba import encode_fba
    face = FapTrack.empty(3)
    face.mask[:, 2] = True
    face.values[:, 2] = [1, 2, 3]
    body = BapTrack.empty(3)
    body.mask[:, 0] = True
    body.values[:, 0] = [10, 20, 30]
    both = tmp_path / "both.fba"
    both.write_bytes(encode_fba(Animation(face=face, body=body)).data)
    (tmp_path / "o.fap").write_text("keep me")
    (tmp_path / "o.bap").mkdir()
    r = run("decode", both, "-o", tmp_path / "o.fap")
    assert r.exit_code == 1 and "o.bap: is a directory" in r.stderr
    assert (tmp_path / "o.fap").read_text() == "keep me"
    os.rmdir(tmp_path / "o.bap")
    assert run("decode", both, "-o", tmp_path / "o.fap").exit_code == 0
    assert (tmp_path / "o.bap").is_file() and (tmp_path / "o.fap").read_text() != "keep me"


def test_cli_nhnt_with_a_directory_part_keeps_the_existing_index(tmp_path):
    from fbacodec.models import synthetic_body
    from fbacodec.scene.btdump import write_bt
    bt = tmp_path / "body.bt"
    bt.write_text(write_bt(synthetic_body()))
    (tmp_path / "x.nhnt").write_bytes(b"user's index")
    (tmp_path / "x.media").mkdir()
    r = run("encode", bt, "-o", tmp_path / "x.nhnt")
    assert r.exit_code == 1 and "x.media: is a directory" in r.stderr
    assert (tmp_path / "x.nhnt").read_bytes() == b"user's index"


def test_cli_outputs_have_open_permissions(tmp_path, umask022):
    src = tmp_path / "a.fap"
    src.write_text(FAP)
    assert run("encode", src, "-o", tmp_path / "a.fba").exit_code == 0
    assert run("decode", tmp_path / "a.fba", "-o", tmp_path / "b.json").exit_code == 0
    assert run("stats", tmp_path / "a.fba", "--plot", tmp_path / "p.png").exit_code == 0
    for n in ("a.fba", "b.json", "p.png"):
        assert mode(tmp_path / n) == 0o644, n


def test_cli_device_output_is_refused(tmp_path):
    src = tmp_path / "a.fap"
    src.write_text(FAP)
    r = run("encode", src, "-o", "/dev/null")
    assert r.exit_code == 1 and "not a regular file" in r.stderr
