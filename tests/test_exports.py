"""The lazy re-exports of ``hmjax``, ``hmjax.data.formats`` and ``hmjax.render``: each
public name resolves to the object its module defines and exports, the TYPE_CHECKING
block lists exactly the same names from the same modules, and importing a package pays
only for what it needs."""

from __future__ import annotations

import ast
import importlib
import inspect
import subprocess
import sys

import pytest

PACKAGES = ["hmjax", "hmjax.data.formats", "hmjax.render"]


def _type_checking_imports(package) -> dict[str, str]:
    """``{name: module}`` imported under the package's ``if TYPE_CHECKING:``."""
    tree = ast.parse(inspect.getsource(package))
    block = next(
        n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING"
    )
    return {a.name: n.module for n in block.body if isinstance(n, ast.ImportFrom) for a in n.names}


@pytest.mark.parametrize("name", PACKAGES)
def test_every_lazy_name_is_its_modules_own_and_listed_for_type_checkers(name):
    package = importlib.import_module(name)
    exports = package._EXPORTS
    assert _type_checking_imports(package) == exports
    assert set(exports) <= set(package.__all__) and set(exports) <= set(dir(package))
    for public, module_name in exports.items():
        module = importlib.import_module(module_name)
        assert public in getattr(module, "__all__", [public]), f"{module_name} hides {public}"
        value = getattr(package, public)
        assert value is getattr(module, public)
        if inspect.isfunction(value) or inspect.isclass(value):  # defined there, not passed on
            assert value.__module__ == module_name, (public, value.__module__)
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        package.no_such_name  # noqa: B018


@pytest.mark.parametrize(
    ("module", "heavy"),
    [
        ("hmjax", {"jax", "pandas", "scipy"}),  # a worker process that starts no JAX
        ("hmjax.data.tts", {"jax", "pandas", "scipy", "praatio"}),  # once per TTS sentence
        ("hmjax.data.formats", {"jax", "pandas", "scipy", "praatio"}),
    ],
)
def test_imports_pay_only_for_what_they_need(module, heavy):
    code = f"import sys, {module}; print(sorted(set({sorted(heavy)!r}) & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_modules_resolve_as_attributes_after_import_hmjax():
    """``hmjax.jdbn.unconstrained.batch_covariance_floor`` after a bare ``import hmjax``, as
    the README and the notebooks write them."""
    code = (
        "import hmjax\n"
        "for dotted in ('jdbn.unconstrained.batch_covariance_floor', 'jdbn.emissions.featurize', "
        "'_util.devices.lanes_mesh', 'data.formats.bvh.read_bvh', 'eval.cca.turn_cca', "
        "'live.stream.HeadMotionStream', 'render.video.render_video'):\n"
        "    value = hmjax\n"
        "    for part in dotted.split('.'):\n"
        "        value = getattr(value, part)\n"
        "    assert callable(value), dotted\n"
        "try:\n"
        "    hmjax.jdbn.no_such_module\n"
        "except AttributeError as err:\n"
        "    print(err)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "module 'hmjax.jdbn' has no attribute 'no_such_module'" in out.stdout
