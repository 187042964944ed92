"""ResNet-18: torchvision's state-dict layout, weights loading and its errors, trunk shapes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from corract.nn.resnet import ResNet18, ResNetBackbone, load_torchvision_weights

KEYS_FILE = Path(__file__).with_name("torchvision_resnet18_keys.txt")


def _torchvision_keys() -> list[tuple[str, tuple[int, ...]]]:
    out = []
    for line in KEYS_FILE.read_text().splitlines():
        if line and not line.startswith("#"):
            key, shape = line.split()
            out.append((key, () if shape == "-" else tuple(int(n) for n in shape.split("x"))))
    return out


def test_state_dict_keys_and_shapes_equal_torchvision() -> None:
    sd = ResNet18().state_dict()
    assert [(k, tuple(v.shape)) for k, v in sd.items()] == _torchvision_keys()
    assert len(sd) == 122


@pytest.fixture(scope="module")
def weights_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    torch.manual_seed(3)
    sd = ResNet18().state_dict()
    # make the running statistics non-trivial so loading them is visible
    for k, v in sd.items():
        if k.endswith("running_mean"):
            v.normal_()
    path = tmp_path_factory.mktemp("w") / "resnet18.pth"
    torch.save(sd, path)
    return path, sd


@pytest.mark.parametrize(("layers", "norm"), [(4, "batch"), (3, "batch"), (4, "group")])
def test_loads_torchvision_weights(weights_file: tuple[Path, dict], layers: int, norm: str) -> None:
    path, sd = weights_file
    bb = ResNetBackbone(layers, norm, weights=str(path))
    own = bb.state_dict()
    assert "fc.weight" not in own
    assert ("layer4.0.conv1.weight" in own) == (layers == 4)
    for k, v in own.items():
        torch.testing.assert_close(v, sd[k], msg=k)


def _bad(tmp_path: Path, name: str, sd: object) -> Path:
    path = tmp_path / name
    torch.save(sd, path)
    return path


def test_bad_weights_files_are_clear_errors(tmp_path: Path) -> None:
    good = ResNet18().state_dict()
    missing = {k: v for k, v in good.items() if k != "layer2.0.downsample.0.weight"}
    p = _bad(tmp_path, "missing.pth", missing)
    with pytest.raises(ValueError, match=r"missing\.pth.*missing keys.*layer2\.0\.downsample\.0"):
        load_torchvision_weights(ResNetBackbone(), p)

    wrong = dict(good, **{"conv1.weight": torch.zeros(64, 1, 7, 7)})
    p = _bad(tmp_path, "wrong.pth", wrong)
    with pytest.raises(ValueError, match=r"wrong\.pth.*conv1\.weight: \(64, 1, 7, 7\) \(expected"):
        load_torchvision_weights(ResNetBackbone(), p)

    extra = dict(good, **{"head.weight": torch.zeros(3)})
    p = _bad(tmp_path, "extra.pth", extra)
    with pytest.raises(ValueError, match=r"extra\.pth.*unexpected keys \['head\.weight'\]"):
        load_torchvision_weights(ResNetBackbone(), p)

    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match=r"junk\.pth.*weights_only"):
        load_torchvision_weights(ResNetBackbone(), junk)

    with pytest.raises(FileNotFoundError, match=r"nope\.pth"):
        ResNetBackbone(weights=str(tmp_path / "nope.pth"))


@pytest.mark.parametrize(("layers", "hw"), [(4, (48, 64)), (3, (96, 128)), (4, (100, 130))])
def test_trunk_output_shape(layers: int, hw: tuple[int, int]) -> None:
    bb = ResNetBackbone(layers).eval()
    with torch.no_grad():
        out = bb(torch.zeros(1, 3, *hw))
    assert out.shape[1] == bb.num_channels == (512 if layers == 4 else 256)
    assert tuple(out.shape[-2:]) == bb.output_hw(*hw)
