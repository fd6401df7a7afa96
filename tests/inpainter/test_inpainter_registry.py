"""The backend registry: every backend is listed, a missing package is refused clearly."""

from __future__ import annotations

import sys
import types

import pytest
from g4splat_shared.enums import InpainterBackend

from g4splat_inpainter import backends
from g4splat_inpainter.backends import DIFFUSION_PACKAGES, BackendUnavailable, create_backend, diffusion_module
from g4splat_inpainter.weights import WEIGHTED_BACKENDS, backend_folder, check_weights


def test_every_backend_is_weight_free_or_a_diffusion_package():
    names = {b for b in InpainterBackend} - {InpainterBackend.MOCK, InpainterBackend.OPENCV}
    assert set(DIFFUSION_PACKAGES) == names == set(WEIGHTED_BACKENDS)
    assert DIFFUSION_PACKAGES[InpainterBackend.DIFFUSERS] == "g4splat_inpainter.backends.diffusers"


def test_a_backend_without_its_package_is_refused_naming_the_module(monkeypatch):
    monkeypatch.setitem(DIFFUSION_PACKAGES, InpainterBackend.SEVA, "g4splat_inpainter.backends.no_such_model")
    with pytest.raises(BackendUnavailable, match=r"'seva' is not part of this installation.*no_such_model\.backend"):
        create_backend(InpainterBackend.SEVA)


def test_a_missing_library_is_named_with_an_install_hint(monkeypatch):
    package = types.ModuleType("fake_model_pkg")
    package.__path__ = []
    monkeypatch.setitem(sys.modules, "fake_model_pkg", package)

    def find(name, *args, **kwargs):
        if name == "fake_model_pkg.weights":
            raise ModuleNotFoundError("No module named 'safetensors'", name="safetensors")
        return real(name, *args, **kwargs)

    real = backends.importlib.import_module
    monkeypatch.setattr(backends.importlib, "import_module", find)
    monkeypatch.setitem(DIFFUSION_PACKAGES, InpainterBackend.VIEWCRAFTER, "fake_model_pkg")
    with pytest.raises(BackendUnavailable, match=r"needs the Python package 'safetensors'.*pip install"):
        diffusion_module(InpainterBackend.VIEWCRAFTER, "weights")


def test_weight_free_backends_have_no_weights_module():
    with pytest.raises(ValueError, match="opencv"):
        diffusion_module(InpainterBackend.OPENCV, "weights")


def test_check_of_a_missing_folder_says_so(tmp_path):
    assert check_weights(InpainterBackend.SEE3D, tmp_path / "absent") == [f"{tmp_path / 'absent'}: not a folder"]


def test_a_deployment_folder_resolves_to_its_backend_subfolder(tmp_path):
    assert backend_folder(tmp_path, "see3d") == tmp_path
    (tmp_path / "see3d").mkdir()
    assert backend_folder(tmp_path, "see3d") == tmp_path / "see3d"
