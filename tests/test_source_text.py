"""Source text hygiene: no control characters in files, none smuggled into docstrings.

A maths docstring that is not a raw string turns ``\\top`` into a TAB and ``\\alpha`` into a
BEL (style brief, convention 13); an editor can also leave CR or other control characters in
a file. Files are those git tracks plus new ones it does not ignore.
"""

import ast
import subprocess
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BINARY_SUFFIXES = {".png", ".jpg", ".jpeg", ".gif", ".pdf", ".wav", ".mp4", ".npz", ".npy"}
BINARY_SUFFIXES |= {".parquet", ".zip", ".gz", ".ico", ".woff", ".woff2", ".ttf"}
# make recipes must start with a TAB; the vendored three.js keeps its GLSL shaders' TABs
TABS_ALLOWED = {"Makefile", "three.min.js"}
CORE = ROOT / "hmjax"  # the flat core modules: hmjax/*.py


def _source_files() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=ROOT,
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    paths = (ROOT / name for name in out.decode().split("\0") if name)
    return sorted(p for p in paths if p.is_file() and p.suffix.lower() not in BINARY_SUFFIXES)


def control_characters(text: str, allowed: str = "\n") -> list[str]:
    """``"line:column U+XXXX"`` for every control character of ``text`` not in ``allowed``."""
    found = []
    for number, line in enumerate(text.split("\n"), 1):
        for column, char in enumerate(line, 1):
            if unicodedata.category(char) == "Cc" and char not in allowed:
                found.append(f"{number}:{column} U+{ord(char):04X}")
    return found


def _docstrings(tree: ast.AST):
    """``(node, docstring constant)`` of the module, every class and every function."""
    kinds = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
    for node in ast.walk(tree):
        if isinstance(node, kinds) and node.body and isinstance(node.body[0], ast.Expr):
            value = node.body[0].value
            if isinstance(value, ast.Constant) and isinstance(value.value, str):
                yield node, value


def test_control_characters_are_found():
    """The checker itself: the corruption of issue 13 (TAB for \\t, BEL for \\a) is caught."""
    corrupted = "$W^\top$ and $\\hat\alpha$"  # a docstring whose r prefix was lost
    assert control_characters(corrupted) == ["1:4 U+0009", "1:18 U+0007"]
    assert control_characters("a\r\nb") == ["1:2 U+000D"]
    assert control_characters("make:\n\trecipe", allowed="\n\t") == []


def test_no_control_characters_in_source_files():
    bad = []
    for path in _source_files():
        name = path.relative_to(ROOT).as_posix()
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as err:
            bad.append(
                f"{name}: not UTF-8 text ({err}); a binary format belongs in BINARY_SUFFIXES"
            )
            continue
        allowed = "\n\t" if path.name in TABS_ALLOWED else "\n"
        bad += [f"{name}:{where}" for where in control_characters(text, allowed)]
    assert not bad, "control characters in source files:\n" + "\n".join(bad)


def test_docstrings_hold_no_control_characters():
    """A lost ``r`` prefix shows in the docstring's value, not in the file's bytes."""
    bad = []
    for path in _source_files():
        if path.suffix == ".py":
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            for _, value in _docstrings(tree):
                bad += [
                    f"{path.relative_to(ROOT)}:{value.lineno}: {where}"
                    for where in control_characters(value.value, "\n")
                ]
    assert not bad, "docstrings with control characters (make them raw strings):\n" + "\n".join(bad)


def test_core_docstrings_with_backslashes_are_raw():
    """Every maths docstring of the core is a raw string (style brief, convention 13)."""
    bad = []
    for path in sorted(CORE.glob("*.py")):
        text = path.read_text(encoding="utf-8")
        for _, value in _docstrings(ast.parse(text)):
            source = ast.get_source_segment(text, value)
            if "\\" in source and source[0] not in "rR":
                bad.append(f"{path.relative_to(ROOT)}:{value.lineno}")
    assert not bad, "docstrings with backslashes that are not raw strings:\n" + "\n".join(bad)
