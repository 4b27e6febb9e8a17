"""The kernel cache is keyed by the sources compiled code is built from (adrswarm._jit)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from adrswarm import _jit


@pytest.fixture(scope="module")
def package_copy(tmp_path_factory) -> Path:
    dest = tmp_path_factory.mktemp("pkg") / "adrswarm"
    shutil.copytree(Path(_jit.__file__).parent, dest, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def _edit(path: Path, text: str) -> str:
    old = path.read_text()
    path.write_text(old + text)
    return old


@pytest.mark.parametrize(
    "module, changes",
    [
        ("interpreter.py", True),  # helpers inlined into the micro and FV kernels
        ("numerics.py", True),  # constants (boundary codes) the kernels read as globals
        ("micro/compiled.py", True),  # a kernel's own file
        ("cli/run.py", False),  # the command line: no compiled code reads it
        ("plot/fields.py", False),
    ],
)
def test_digest_follows_what_compiled_code_reads(package_copy, module, changes):
    before = _jit.kernel_sources_digest(str(package_copy))
    assert before == _jit.kernel_sources_digest(str(Path(_jit.__file__).parent))  # a copy: same
    path = package_copy / module
    old = _edit(path, "\n# edited\n")
    try:
        after = _jit.kernel_sources_digest(str(package_copy))
    finally:
        path.write_text(old)
    assert (after != before) is changes


def test_kernels_are_cached_in_the_keyed_directory():
    from adrswarm.micro import compiled

    name = Path(_jit.cache_dir()).name
    assert name == f"adrswarm-kernels-{_jit.kernel_sources_digest()[:16]}"
    # numba chose each kernel's cache directory when it was decorated
    assert compiled.advance._cache._cache_path.startswith(_jit.cache_dir())
