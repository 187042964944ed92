"""The committed URDFs are what the generator writes from `sim.geometry` (one place per fact)."""

from __future__ import annotations

import pytest

from sim.assets import make_urdf


@pytest.mark.parametrize("path", sorted(make_urdf.urdf_texts()), ids=lambda p: p.name)
def test_committed_urdf_equals_generator(path):
    assert path.is_file(), f"{path} missing: run python -m sim.assets.make_urdf"
    assert path.read_text() == make_urdf.urdf_texts()[path], (
        f"{path} differs from the generator (sim/geometry.py changed?): "
        "run python -m sim.assets.make_urdf"
    )


def test_generator_writes_atomically(tmp_path, monkeypatch):
    # main() writes every URDF with the atomic helper; pointed at a copy it reproduces the files
    target = {tmp_path / p.name: text for p, text in make_urdf.urdf_texts().items()}
    monkeypatch.setattr(make_urdf, "urdf_texts", lambda: target)
    make_urdf.main()
    assert {p.name for p in tmp_path.iterdir()} == {"piper_x.urdf", "stage.urdf"}
    for p, text in target.items():
        assert p.read_text() == text
