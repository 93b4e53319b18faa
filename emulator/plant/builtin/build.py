"""Build the built-in FumeTruck FMU from the package's C sources and cache it by content hash.

`python -m emulator.plant.builtin.build` builds (if needed) and prints the path of the FMU.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

import fmpy
from fmpy.build import build_platform_binary

from emulator.plant.builtin import variables

_PACKAGE = "emulator.plant.builtin"


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "fume-hil"


def _sources() -> dict[str, bytes]:
    # importlib.resources so that this works from an installed wheel, not only a checkout
    root = resources.files(_PACKAGE) / "sources"
    return {f.name: f.read_bytes() for f in root.iterdir() if f.name.endswith((".c", ".h"))}


def _digest(sources: dict[str, bytes]) -> str:
    """Hash of everything the binary depends on: generator, sources, FMPy headers, platform."""
    h = hashlib.sha256(f"{fmpy.__version__} {fmpy.platform}".encode())
    for name in ("variables.py", "build.py"):
        h.update((resources.files(_PACKAGE) / name).read_bytes())
    for name in sorted(sources):
        h.update(name.encode() + b"\0" + sources[name])
    return h.hexdigest()


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Send cmake's chatter to stderr so that stdout carries only the FMU path."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _ensure_cmake() -> None:
    if shutil.which("cmake") is None:
        import cmake  # FMPy depends on the cmake wheel; its bin dir is off PATH outside an activated venv

        os.environ["PATH"] = cmake.CMAKE_BIN_DIR + os.pathsep + os.environ.get("PATH", "")


def _zip_tree(root: Path, target: Path) -> None:
    """Zip `root` to `target` atomically (temp name + rename), so readers never see half a file."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, part = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
        os.replace(part, target)
    except BaseException:
        os.unlink(part)
        raise


def build_fmu(force: bool = False) -> Path:
    """Return the path of the cached FumeTruck FMU, building it first if needed (or if `force`)."""
    sources = _sources()
    digest = _digest(sources)
    target = cache_dir() / f"{variables.MODEL_IDENTIFIER}-{digest[:16]}.fmu"
    if target.is_file() and not force:
        return target
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    with tempfile.TemporaryDirectory(prefix="fume-fmu-") as tmp:
        unzipdir, build_dir = Path(tmp) / "fmu", Path(tmp) / "build"
        (unzipdir / "sources").mkdir(parents=True)
        build_dir.mkdir()
        for name, data in sources.items():
            (unzipdir / "sources" / name).write_bytes(data)
        (unzipdir / "sources" / "variables.h").write_text(variables.variables_header(guid))
        c_files = tuple(sorted(n for n in sources if n.endswith(".c")))
        (unzipdir / "modelDescription.xml").write_text(variables.model_description_xml(guid, c_files))
        _ensure_cmake()
        # link libm explicitly so that hosts other than Python (which already has it) can load the FMU
        options = {} if fmpy.system == "windows" else {"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"}
        try:
            with _stdout_to_stderr():
                build_platform_binary(unzipdir, build_dir=build_dir, cmake_options=options)
        except subprocess.CalledProcessError as e:
            raise RuntimeError(f"building the {variables.MODEL_IDENTIFIER} FMU failed: {e}") from None
        _zip_tree(unzipdir, target)
    return target


if __name__ == "__main__":
    print(build_fmu(force="--force" in sys.argv[1:]))
