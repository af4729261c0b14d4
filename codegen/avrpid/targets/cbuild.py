"""Build and import cffi API-mode extension modules, out of line and cached by content.

A module's name carries a hash of everything that goes into it (cdef, sources,
headers, flags), so a stale build is never imported and rebuilding is only
needed after a change.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import ModuleType

import cffi

from avrpid.targets.paths import BUILD

# Python's own CFLAGS carry -fwrapv, which would define signed overflow and blind UBSan to it.
FLAGS = ("-std=c99", "-fno-wrapv", "-Wall", "-Wextra", "-Wconversion", "-Werror")


def _digest(*parts: str | bytes) -> str:
    hasher = hashlib.sha256()
    for part in parts:
        hasher.update(part.encode() if isinstance(part, str) else part)
        hasher.update(b"\0")
    return hasher.hexdigest()[:12]


def build(
    stem: str,
    cdef: str,
    source: str,
    *,
    sources: Sequence[Path] = (),
    include_dirs: Sequence[Path] = (),
    depends: Sequence[Path] = (),
    compile_args: Sequence[str] = (),
    link_args: Sequence[str] = (),
    libraries: Sequence[str] = (),
    compiler: str | None = None,
) -> ModuleType:
    """Compile (if needed) and import the cffi module ``stem_<hash>`` under build/cffi, with ``compiler`` (a
    C compiler driver that also links, such as clang) in place of Python's own where it is given."""
    inputs = [*sources, *depends]
    digest = _digest(cdef, source, *map(str, include_dirs), *compile_args, *link_args, *libraries,
                     compiler or "", *(path.read_bytes() for path in inputs))
    name = f"{stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    directory = BUILD / "cffi"
    matches = list(directory.glob(f"{name}.*.so")) + list(directory.glob(f"{name}.so"))
    if not matches:
        builder = cffi.FFI()
        builder.cdef(cdef)
        builder.set_source(
            name,
            source,
            sources=[str(path) for path in sources],
            include_dirs=[str(path) for path in include_dirs],
            extra_compile_args=[*FLAGS, *compile_args],
            extra_link_args=list(link_args),
            libraries=list(libraries),
        )
        directory.mkdir(parents=True, exist_ok=True)
        with _compiler(compiler):
            matches = [Path(builder.compile(tmpdir=str(directory / "work" / name), verbose=False))]
        # builder.compile puts the .so in its tmpdir; keep it beside the others for the cache lookup.
        target = directory / matches[0].name
        matches[0].replace(target)
        matches = [target]
    spec = importlib.util.spec_from_file_location(name, matches[0])
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[name] = module
    return module


@contextlib.contextmanager
def _compiler(compiler: str | None) -> Iterator[None]:
    """setuptools compiles with $CC and links with $LDSHARED: both name ``compiler`` for the build's duration."""
    if compiler is None:
        yield
        return
    saved = {name: os.environ.get(name) for name in ("CC", "LDSHARED")}
    os.environ.update(CC=compiler, LDSHARED=f"{compiler} -shared")
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
