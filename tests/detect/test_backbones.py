"""Backbones: every tap has the documented stride and channel count; weights load or fail
clearly."""

from __future__ import annotations

import pytest
import torch
import torchvision

from roadsight.core.errors import ConfigError, RoadsightError
from roadsight.detect.backbones import build_backbone

# (backbone, tap, channels, stride) as documented in detect/backbones.py and trunks.py.
DOCUMENTED = [
    ("vgg16", "conv4_3", 512, 8), ("vgg16", "conv5_3", 512, 16), ("vgg16", "conv6", 1024, 16),
    ("resnet50", "layer2", 512, 8), ("resnet50", "layer3", 1024, 16),
    ("resnet50", "layer4", 2048, 32), ("resnet101", "layer3", 1024, 16),
    ("squeezenet_v1", "fire5", 256, 8), ("squeezenet_v1", "fire6", 384, 16),
    ("squeezenet_v1", "fire9", 512, 16), ("squeezenet_v1", "fire11", 768, 16),
    ("squeezenet_v2", "fire6", 384, 8), ("squeezenet_v2", "fire9", 512, 16),
    ("squeezenet_v2", "fire11", 512, 16),
    ("mobilenet_v1", "conv5", 256, 8), ("mobilenet_v1", "conv11", 512, 16),
    ("mobilenet_v1", "conv13", 1024, 32),
    ("mobilenet_v2", "c3", 32, 8), ("mobilenet_v2", "c4", 96, 16), ("mobilenet_v2", "c5", 1280, 32),
    ("mobilenet_v3_large", "c3", 40, 8), ("mobilenet_v3_large", "c4", 112, 16),
    ("mobilenet_v3_large", "c5", 960, 32),
]


@pytest.mark.parametrize("name", sorted({d[0] for d in DOCUMENTED}))
def test_taps_have_documented_channels_and_strides(name: str) -> None:
    rows = [d for d in DOCUMENTED if d[0] == name]
    backbone = build_backbone(name, [tap for _, tap, _, _ in rows]).eval()
    with torch.no_grad():
        out = backbone(torch.rand(1, 3, 64, 128))
    assert list(out) == [tap for _, tap, _, _ in rows]
    for _, tap, channels, stride in rows:
        assert backbone.channels[tap] == channels and backbone.strides[tap] == stride
        assert tuple(out[tap].shape[1:]) == (channels, 64 // stride, 128 // stride), tap


def test_squeezenet_v1_gives_squeezedets_78_by_24_grid() -> None:
    backbone = build_backbone("squeezenet_v1", ["fire11"]).eval()
    with torch.no_grad():
        assert backbone(torch.rand(1, 3, 384, 1248))["fire11"].shape[-2:] == (24, 78)


def test_layers_after_the_deepest_tap_are_dropped() -> None:
    backbone = build_backbone("squeezenet_v1", ["fire5"])
    assert list(backbone.stages) == ["conv1", "fire2", "fire3", "fire4", "fire5"]


def test_deepest_tap_is_the_last_stage_tapped_whatever_the_listed_order() -> None:
    assert build_backbone("squeezenet_v1", ["fire11", "fire5"]).deepest_tap == "fire11"
    assert build_backbone("squeezenet_v1", ["fire5", "fire11"]).deepest_tap == "fire11"


def test_wide_squeezenet_v2_has_squeezedet_plus_squeeze_widths() -> None:
    backbone = build_backbone("squeezenet_v2", ["fire9"], wide=True)
    assert backbone.stages["fire9"][-1].squeeze[0].out_channels == 384
    assert build_backbone("squeezenet_v2", ["fire9"]).stages["fire9"][-1].squeeze[0] \
        .out_channels == 64


def test_batch_norm_option_adds_batch_norm_to_squeezenet_only() -> None:
    with_bn = build_backbone("squeezenet_v1", ["fire3"], batch_norm=True)
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in with_bn.modules())
    with pytest.raises(ConfigError, match="batch_norm"):
        build_backbone("vgg16", ["conv4_3"], batch_norm=True)


def test_unknown_tap_names_the_available_ones() -> None:
    with pytest.raises(ConfigError, match="fire11"):
        build_backbone("squeezenet_v1", ["fire12"])


def test_weights_path_loads_torchvision_squeezenet_into_the_trunk(tmp_path) -> None:
    reference = torchvision.models.squeezenet1_1()
    torch.save(reference.state_dict(), tmp_path / "sq.pth")
    backbone = build_backbone("squeezenet_v1", ["fire9"], weights=str(tmp_path / "sq.pth"))
    assert torch.equal(backbone.stages["conv1"][0].weight, reference.features[0].weight)
    assert torch.equal(backbone.stages["fire9"][-1].expand3x3[0].weight,
                       reference.features[12].expand3x3.weight)


def test_imagenet_offline_names_the_cache_file_and_the_weights_path_option(monkeypatch) -> None:
    def offline(*args, **kwargs):
        raise OSError("network unreachable")

    monkeypatch.setattr(torchvision.models._api, "load_state_dict_from_url", offline)
    with pytest.raises(RoadsightError, match=r"squeezenet1_1-b8a52dc0\.pth.*--weights PATH"):
        build_backbone("squeezenet_v1", ["fire9"], weights="imagenet")


def test_mobilenet_v1_imagenet_fails_and_points_to_weights_path() -> None:
    with pytest.raises(RoadsightError, match="--weights PATH"):
        build_backbone("mobilenet_v1", ["conv11"], weights="imagenet")
