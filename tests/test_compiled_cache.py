"""The numba cache directory per version of the compiled code (roverpath.compiled_cache)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from roverpath import compiled_cache as cc


def _package(root: Path) -> Path:
    """A package with two compiled modules (one inlining the other's helper) and a plain one."""
    pkg = root / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "helpers.py").write_text(
        "import numba\n\n@numba.njit(inline='always')\ndef h(x):\n    return x + 1\n"
    )
    (pkg / "sub" / "kernel.py").write_text(
        "from numba import njit\nfrom pkg.helpers import h\n\n"
        "@njit(cache=True)\ndef k(x):\n    return h(x)\n"
    )
    (pkg / "routes.py").write_text("def route():\n    return 'ok'\n")
    return pkg


def test_the_stamp_follows_every_compiled_module_and_nothing_else(tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    assert [p.name for p in cc.compiled_sources(pkg)] == ["helpers.py", "kernel.py"]
    first = cc.source_stamp(pkg)
    assert cc.source_stamp(pkg) == first  # deterministic
    (pkg / "routes.py").write_text("def route():\n    return 'changed'\n")
    assert cc.source_stamp(pkg) == first  # no compiled code changed: the cache is kept
    # the inlined helper changed, the kernel's own file did not: numba alone would not notice
    (pkg / "helpers.py").write_text(
        "import numba\n\n@numba.njit(inline='always')\ndef h(x):\n    return x + 2\n"
    )
    assert cc.source_stamp(pkg) != first


def test_the_directory_lies_below_the_chosen_root_and_older_stamps_are_pruned(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pkg = _package(tmp_path)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    chosen = cc.versioned_cache_dir(pkg)
    assert chosen is not None
    root, first = chosen
    assert root == tmp_path / "cache" and first.parent.parent == root
    assert first.name == cc.source_stamp(pkg) and first.is_dir()
    os.utime(first, (999.0, 999.0))
    stamps = []
    for n in range(cc.KEEP_STAMPS + 2):
        (pkg / "helpers.py").write_text(f"import numba\nX = {n}\n")
        chosen = cc.versioned_cache_dir(pkg)
        assert chosen is not None
        stamps.append(chosen[1])
        os.utime(chosen[1], (1000.0 + n, 1000.0 + n))  # a strict order for the pruning
    kept = sorted(p for p in first.parent.iterdir())
    assert kept == sorted(stamps[-cc.KEEP_STAMPS :])


def test_an_unwritable_root_falls_back_to_the_temporary_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # re-read TMPDIR
    chosen = cc.versioned_cache_dir(_package(tmp_path))
    assert chosen is not None
    assert chosen[0] == tmp_path / "tmp" / f"roverpath-numba-{os.getuid()}"


def test_an_inherited_versioned_directory_is_kept_and_another_one_is_a_root(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A child inherits its parent's NUMBA_CACHE_DIR (whatever else of the environment it
    drops); bench_dynamics gives a child an empty one to time a cold compile."""
    pkg = _package(tmp_path)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    parent = cc.versioned_cache_dir(pkg)
    assert parent is not None
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(parent[1]))
    assert cc.versioned_cache_dir(pkg) == parent  # not nested below itself
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "empty"))
    chosen = cc.versioned_cache_dir(pkg)
    assert chosen is not None and chosen[0] == tmp_path / "empty"


def test_kernels_compile_into_the_versioned_directory_and_a_child_does_not_nest(
    tmp_path: Path,
) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    script = (
        "import os, subprocess, sys\n"
        "import roverpath\n"
        "import numba.core.config as c\n"
        "import numpy as np\n"
        "from roverpath.dynamics.kernel import terrain_height\n"
        "terrain_height(np.zeros((3, 3)), 1.0, 0.5, 0.5)\n"
        "print(os.environ['NUMBA_CACHE_DIR'])\n"
        "print(c.CACHE_DIR)\n"
        "child = 'import roverpath, os; print(os.environ[\"NUMBA_CACHE_DIR\"])'\n"
        "env = {k: v for k, v in os.environ.items() if not k.startswith('ROVERPATH_')}\n"
        "print(subprocess.run([sys.executable, '-c', child], capture_output=True, text=True,"
        " check=True, env=env).stdout.strip())\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    directory = Path(out[0])
    assert out[1] == out[0] == out[2]  # numba reads it, and a child keeps it as it is
    assert directory.parent.parent == tmp_path / "cache"
    assert directory.name == cc.source_stamp()
    assert any(p.name.startswith("kernel.terrain_height") for p in directory.rglob("*.nbi"))
