"""The figures command's back end writes its three PNGs."""

from wam_tt.primitives.figures import write_dmp_figures


def test_write_dmp_figures(tmp_path):
    paths = write_dmp_figures(tmp_path / "figs")
    assert len(paths) == 3
    for path in paths:
        assert path.suffix == ".png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
