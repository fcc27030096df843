"""Where ``package://`` meshes are found: explicit folders, the URDF's, ROS, installed."""

from __future__ import annotations

import contextlib
import os
import site
import sys
from collections.abc import Iterable, Mapping
from functools import lru_cache
from pathlib import Path

from .errors import MeshNotFound, UnsafeMeshPath


@lru_cache(maxsize=1)
def installed_share_dirs() -> tuple[Path, ...]:
    """``share`` folders of this Python's installation prefixes.

    Robot-description wheels (example-robot-data, via cmeel) install their package
    folders under ``<site-packages>/cmeel.prefix/share/<pkg>``; conda and system-style
    installs under ``<sys.prefix>/share/<pkg>``.
    """
    site_dirs: list[str] = []
    with contextlib.suppress(AttributeError):  # some embedded interpreters lack it
        site_dirs.extend(site.getsitepackages())
    user_site = site.getusersitepackages()
    if isinstance(user_site, str):
        site_dirs.append(user_site)
    site_dirs.extend(p for p in sys.path if p.endswith("site-packages"))
    candidates = [Path(d) / "cmeel.prefix" / "share" for d in site_dirs]
    candidates.append(Path(sys.prefix) / "share")
    return _existing_unique(candidates)


def _existing_unique(paths: Iterable[Path]) -> tuple[Path, ...]:
    out: list[Path] = []
    for p in paths:
        p = Path(os.path.abspath(p))
        if p not in out and p.is_dir():
            out.append(p)
    return tuple(out)


def package_search_dirs(environ: Mapping[str, str] | None = None) -> tuple[Path, ...]:
    """Folders ``package://`` is looked up in after the explicit and the URDF's own.

    In order: each ``ROS_PACKAGE_PATH`` entry (a package folder or a folder of
    packages), ``<prefix>/share`` for each ``AMENT_PREFIX_PATH`` entry, then
    :func:`installed_share_dirs`. Only existing folders are kept.
    """
    env = os.environ if environ is None else environ
    dirs: list[Path] = []
    for entry in env.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry.strip():
            dirs.append(Path(entry.strip()).expanduser())
    for entry in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry.strip():
            dirs.append(Path(entry.strip()).expanduser() / "share")
    dirs.extend(installed_share_dirs())
    return _existing_unique(dirs)


def _package_roots(pkg: str, dirs: Iterable[Path]) -> list[Path]:
    """Candidate folders of package ``pkg``: ``d`` itself when named ``pkg``, and ``d/pkg``."""
    roots: list[Path] = []
    for d in dirs:
        d = Path(os.path.abspath(d))
        for root in ((d,) if d.name == pkg else ()) + (d / pkg,):
            if root not in roots:
                roots.append(root)
    return roots


def _inside(root: Path, rest: str, filename: str) -> Path:
    """``root/rest`` normalised, refused if the URDF's text makes it leave ``root``.

    The check is on the path as written (``..`` segments), not on symlink targets: an
    installed package (or ``colcon --symlink-install``) may link its files elsewhere.
    """
    path = Path(os.path.normpath(root / rest))
    if not path.is_relative_to(root):
        raise UnsafeMeshPath(f"mesh '{filename}' points outside the robot's folder {root}")
    return path


def resolve_mesh_path(
    filename: str,
    urdf_dir: Path,
    package_dirs: Iterable[Path] = (),
    search_dirs: Iterable[Path] = (),
) -> Path:
    """Resolve a URDF mesh reference, refusing anything outside the robot's folders.

    ``package://pkg/rest`` is looked up as ``<root>/rest`` for each package folder
    ``root`` of ``pkg`` (a folder ``d`` named ``pkg``, or ``d/pkg``) with ``d`` taken
    from, in order: ``package_dirs``, the URDF folder and its ancestors, ``search_dirs``
    (see :func:`package_search_dirs`). A relative path is relative to the URDF folder.
    Absolute paths, ``file://`` and paths whose ``..`` leave the folder are refused.
    """
    urdf_dir = Path(urdf_dir).resolve()
    if filename.startswith("file://") or Path(filename).is_absolute():
        raise UnsafeMeshPath(
            f"mesh '{filename}' is an absolute path; meshes must live in the robot's folder"
        )
    if not filename.startswith("package://"):
        path = _inside(urdf_dir, filename, filename)
        if path.is_file():
            return path.resolve()
        raise MeshNotFound(f"mesh '{filename}' not found (looked for: {path})")
    rest = filename[len("package://") :]
    pkg, _, sub = rest.partition("/")
    dirs = [*package_dirs, urdf_dir, *urdf_dir.parents, *search_dirs]
    roots = _package_roots(pkg, dirs)
    tried: list[Path] = []
    for root in roots:
        path = _inside(root, sub, filename)
        if path.is_file():
            return path.resolve()
        if root.is_dir():
            tried.append(path)
    if tried:
        looked = ", ".join(str(p) for p in tried[:4])
        raise MeshNotFound(f"mesh '{filename}' not found in package '{pkg}' (looked for: {looked})")
    searched = ", ".join(str(Path(d)) for d in [*package_dirs, *search_dirs][:6]) or "none"
    raise MeshNotFound(
        f"mesh '{filename}': package '{pkg}' not found beside the URDF nor in the package "
        f"folders ({searched}); pass its parent folder as a package dir (--package-dir), "
        "set ROS_PACKAGE_PATH or AMENT_PREFIX_PATH, or install the robot-description package"
    )
