"""``--device`` names: a typo is one line and exit code 2, never torch's traceback."""

from __future__ import annotations

import pytest

from roadsight.core.device import resolve_device
from roadsight.core.errors import RoadsightError


def test_cpu_and_auto_resolve() -> None:
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type in ("cpu", "cuda")


@pytest.mark.parametrize("name", ["gpu", "cuda:x", ""])
def test_a_device_torch_does_not_know_is_a_roadsight_error(name: str) -> None:
    with pytest.raises(RoadsightError, match="expected cpu, cuda, cuda:N or auto"):
        resolve_device(name)
