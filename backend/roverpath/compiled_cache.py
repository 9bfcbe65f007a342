"""Where numba keeps the compiled kernels: one directory per version of the compiled code.

numba's on-disk cache (``cache=True``) checks only the source file of the function it compiled.
A kernel that inlines a helper from another module (``lattice`` helpers in the planner's
kernels, the force table in the run loop) is loaded from the cache unchanged after that helper
was edited, and runs the old helper. So roverpath chooses the cache directory itself: below the
root numba would use (``NUMBA_CACHE_DIR`` when set, else the user's cache directory), one
subdirectory per installed package and in it one per *stamp*, a hash of every module of the
package that imports numba. Only such modules hold compiled code, and compiled code calls only
compiled code, so any edit that can change a kernel changes the stamp, and the kernels are
compiled afresh into a new directory; an edit anywhere else keeps the cache. The two most
recent stamps of a package are kept, older ones removed.

:func:`use_versioned_cache` runs when ``roverpath`` is imported, before any kernel is compiled.
A directory it cannot write is skipped for the next candidate (the system's temporary
directory), and if none is writable numba is left to its own default.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

#: stamps kept per package directory (the running one and the one before it)
KEEP_STAMPS = 2

_PACKAGE_DIR = Path(__file__).resolve().parent


def compiled_sources(package_dir: Path = _PACKAGE_DIR) -> list[Path]:
    """The package's modules that import numba, in a fixed order."""
    found = []
    for path in sorted(package_dir.rglob("*.py")):
        try:
            text = path.read_text(encoding="utf-8")
        except OSError:
            continue
        if "import numba" in text or "from numba" in text:
            found.append(path)
    return found


def source_stamp(package_dir: Path = _PACKAGE_DIR) -> str:
    """A hash of the compiled modules' paths (relative to the package) and contents, and of the
    Python version (numba's own index already rejects another numba's files)."""
    digest = hashlib.blake2b(digest_size=10)
    digest.update(f"{sys.version_info[:2]}".encode())
    for path in compiled_sources(package_dir):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def _roots(package_key: str, stamp: str) -> list[Path]:
    """Where the cache may go, first choice first: ``NUMBA_CACHE_DIR`` as the root (unless it
    is already this version's directory, as a child process inherits it from its parent: then
    that directory's root), else the user's cache directory; then the system's temporary
    directory."""
    roots = []
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        path = Path(given)
        versioned = path.name == stamp and path.parent.name == f"roverpath-{package_key}"
        roots.append(path.parent.parent if versioned else path)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        roots.append((Path(xdg) if xdg else Path.home() / ".cache") / "roverpath" / "numba")
    user = os.getuid() if hasattr(os, "getuid") else "user"
    roots.append(Path(tempfile.gettempdir()) / f"roverpath-numba-{user}")
    return roots


def _writable(directory: Path) -> bool:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory):
            pass
    except OSError:
        return False
    return True


def _prune(package_root: Path, keep: Path) -> None:
    """Remove the package's older stamps, keeping ``keep`` and the most recent others."""
    try:
        others = [p for p in package_root.iterdir() if p.is_dir() and p != keep]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return
    for old in others[KEEP_STAMPS - 1 :]:
        shutil.rmtree(old, ignore_errors=True)


def versioned_cache_dir(package_dir: Path = _PACKAGE_DIR) -> tuple[Path, Path] | None:
    """The root and the writable cache directory for this version of the compiled code, or
    None."""
    package_key = hashlib.blake2b(str(package_dir).encode(), digest_size=6).hexdigest()
    stamp = source_stamp(package_dir)
    for root in _roots(package_key, stamp):
        package_root = root / f"roverpath-{package_key}"
        directory = package_root / stamp
        if _writable(directory):
            os.utime(directory)  # the most recent stamp, for pruning
            _prune(package_root, directory)
            return root, directory
    return None


def use_versioned_cache() -> Path | None:
    """Point numba's cache at :func:`versioned_cache_dir` (set in the environment, which numba
    re-reads, and in numba's configuration if numba is imported already). Returns the
    directory, or None when numba keeps its own default."""
    try:
        chosen = versioned_cache_dir()
    except OSError:
        return None
    if chosen is None:
        return None
    _, directory = chosen
    os.environ["NUMBA_CACHE_DIR"] = str(directory)
    numba_config = sys.modules.get("numba.core.config")
    if numba_config is not None:
        numba_config.CACHE_DIR = str(directory)  # type: ignore[attr-defined]
    return directory
