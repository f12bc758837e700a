"""Object sets as data: the YAML file of one set, its validation and the mesh loader. ROS-free.

```yaml
name: my_shapes
description: two shapes                   # optional
centre_height_m: 0.05                     # optional: hemisphere centre above the table (default 0.05)
default_radius_m: 0.40                    # optional: camera distance (default 0.40)
classes:
  - {name: s1, mesh: "pybullet_data:random_urdfs/120/120.obj", size_m: 0.11, rgba: [0.7, 0.7, 0.75, 1]}
  - {name: s2, mesh: meshes/cup.obj, rpy_deg: [90, 0, 0], size_m: 0.10, texture: cup.png}
```

``mesh`` / ``texture``: a path relative to the YAML file, an absolute path, or ``pybullet_data:<path>`` for a
file shipped with pybullet. ``size_m``: the largest extent after scaling (uniform scale), or ``extent_m: [x, y,
z]`` (the mesh's axes scaled to these extents before the rotation ``rpy_deg``). Optional ``rpy_deg`` (the rotation
that stands the mesh upright, z up, front toward +x), ``rgba`` (default white), ``texture`` (applied to the whole
mesh; a mesh's own material textures load with it). Every object is centred on the turntable axis and stands on
the table.

Instead of meshes a set may name a ``generator`` drawn by code (``cups``: the generated cup with one imprint
texture per class, ``figures``: the primitive toy figure); its classes are names only. The built-in sets
(``avr_sim/object_sets/*.yaml``) are written this way.

A set from a user's file carries a ``content_key``: a SHA-256 of its YAML's settings and of the bytes of every
mesh, material and texture file, which enters the model-view cache key, so an edited mesh is never served from a
stale cache. Errors name the file, the class and the field.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import yaml

PYBULLET_PREFIX = "pybullet_data:"
_SET_FIELDS = ("name", "description", "centre_height_m", "default_radius_m", "generator", "classes")
_CLASS_FIELDS = ("name", "mesh", "size_m", "extent_m", "rpy_deg", "rgba", "texture")
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


class ObjectSetFileError(ValueError):
    """An object set file that cannot be used: the message names the file, the class and the field."""


@dataclass(frozen=True)
class MeshClass:
    """One class of a mesh set: where its mesh is and how it is scaled, turned and coloured."""

    name: str
    mesh: Path
    rpy: tuple[float, float, float]  # radians
    size: float | None  # m: largest extent after scaling (uniform scale)
    extent: tuple[float, float, float] | None  # m: per-axis extents of the mesh before the rotation
    rgba: tuple[float, float, float, float]
    texture: Path | None


@dataclass(frozen=True)
class ObjectSetSpec:
    """What an object set file says (validated)."""

    source: Path
    name: str
    description: str
    centre_height: float
    default_radius: float
    generator: str | None
    class_names: tuple[str, ...]
    meshes: Mapping[str, MeshClass]
    content_key: str


def resolve_path(text: str, base: Path) -> Path:
    """A ``mesh`` / ``texture`` value: ``pybullet_data:<path>``, an absolute path or one relative to ``base``."""
    if text.startswith(PYBULLET_PREFIX):
        return Path(pybullet_data.getDataPath()) / text[len(PYBULLET_PREFIX):]
    path = Path(os.path.expanduser(text))
    return path if path.is_absolute() else base / path


def _numbers(value: object, n: int, where: str, field: str, positive: bool = False) -> tuple[float, ...]:
    items = list(value) if isinstance(value, (list, tuple)) else []
    ok = len(items) == n and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in items)
    if ok and positive:
        ok = all(float(v) > 0 for v in items)
    if not ok:
        need = f"a list of {n} {'positive ' if positive else ''}numbers"
        raise ObjectSetFileError(f"{where}: field '{field}' must be {need}, got {value!r}")
    return tuple(float(v) for v in items)


def _positive(value: object, where: str, field: str) -> float:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise ObjectSetFileError(f"{where}: field '{field}' must be a number > 0 (metres), got {value!r}")
    return float(value)


def _mesh_class(entry: Mapping[str, object], name: str, where: str, base: Path) -> MeshClass:
    mesh_text = entry.get("mesh")
    if not isinstance(mesh_text, str) or not mesh_text:
        raise ObjectSetFileError(f"{where}: field 'mesh' is missing (a path relative to the file, an absolute path "
                                 f"or {PYBULLET_PREFIX}<path>)")
    mesh = resolve_path(mesh_text, base)
    if not mesh.is_file():
        raise ObjectSetFileError(f"{where}: field 'mesh': {mesh} does not exist")
    if mesh.suffix.lower() != ".obj":
        raise ObjectSetFileError(f"{where}: field 'mesh': {mesh} is not a Wavefront .obj file")
    if ("size_m" in entry) == ("extent_m" in entry):
        raise ObjectSetFileError(f"{where}: give exactly one of the fields 'size_m' (largest extent, m) and "
                                 "'extent_m' ([x, y, z] m)")
    size = _positive(entry["size_m"], where, "size_m") if "size_m" in entry else None
    extent = _numbers(entry["extent_m"], 3, where, "extent_m", positive=True) if "extent_m" in entry else None
    rpy = tuple(np.radians(v) for v in _numbers(entry.get("rpy_deg", [0, 0, 0]), 3, where, "rpy_deg"))
    rgba = _numbers(entry.get("rgba", [1, 1, 1, 1]), 4, where, "rgba")
    if not all(0.0 <= v <= 1.0 for v in rgba):
        raise ObjectSetFileError(f"{where}: field 'rgba' must hold 4 numbers in [0, 1], got {list(rgba)}")
    texture = None
    if entry.get("texture") is not None:
        if not isinstance(entry["texture"], str):
            raise ObjectSetFileError(f"{where}: field 'texture' must be a path, got {entry['texture']!r}")
        texture = resolve_path(entry["texture"], base)
        if not texture.is_file():
            raise ObjectSetFileError(f"{where}: field 'texture': {texture} does not exist")
    if np.max(_obj_vertices(mesh), initial=-np.inf) == -np.inf:
        raise ObjectSetFileError(f"{where}: field 'mesh': {mesh} has no vertices ('v x y z' lines)")
    return MeshClass(name, mesh, (float(rpy[0]), float(rpy[1]), float(rpy[2])), size,
                     None if extent is None else (extent[0], extent[1], extent[2]), (rgba[0], rgba[1], rgba[2], rgba[3]),
                     texture)


def _one_line(exc: BaseException) -> str:
    """A YAML error as one line (where and what: ``line 3, column 1: expected ',' or ']'``), others as they are."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if isinstance(exc, yaml.YAMLError) and mark is not None and problem:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return " ".join(str(exc).split())


def parse_object_set_file(path: str | os.PathLike[str], generators: Mapping[str, Sequence[str] | None],
                          builtin: bool = False) -> ObjectSetSpec:
    """Read and validate an object set file. ``generators``: the code-drawn sets' names -> the class names they
    can draw (None: any). ``builtin``: a shipped set (no content key: its geometry is versioned by the code)."""
    path = Path(path)
    if not path.is_file():
        raise ObjectSetFileError(f"object set file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ObjectSetFileError(f"object set file {path} is not readable YAML: {_one_line(exc)}") from exc
    if not isinstance(data, dict):
        raise ObjectSetFileError(f"object set file {path} must be a mapping with 'name' and 'classes'")
    unknown = sorted(set(data) - set(_SET_FIELDS))
    if unknown:
        raise ObjectSetFileError(f"object set file {path}: unknown field(s) {', '.join(map(str, unknown))}; known: "
                                 f"{', '.join(_SET_FIELDS)}")
    name = data.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise ObjectSetFileError(f"object set file {path}: field 'name' must be a name of letters, digits, '_', "
                                 f"'-', '.', got {name!r}")
    generator = data.get("generator")
    if generator is not None and generator not in generators:
        raise ObjectSetFileError(f"object set file {path}: field 'generator' = {generator!r} is none of "
                                 f"{', '.join(sorted(generators))}")
    classes = data.get("classes")
    if not isinstance(classes, list) or not classes:
        raise ObjectSetFileError(f"object set file {path}: field 'classes' must be a non-empty list")
    names: list[str] = []
    meshes: dict[str, MeshClass] = {}
    for i, entry in enumerate(classes):
        where = f"object set file {path}: classes[{i}]"
        if isinstance(entry, str) and generator is not None:
            entry = {"name": entry}
        if not isinstance(entry, dict):
            raise ObjectSetFileError(f"{where} must be a mapping {{name: ..., mesh: ..., size_m: ...}}, got {entry!r}")
        cname = entry.get("name")
        if not isinstance(cname, str) or not _NAME.match(cname):
            raise ObjectSetFileError(f"{where}: field 'name' must be a name of letters, digits, '_', '-', '.', "
                                     f"got {cname!r}")
        where = f"object set file {path}: class {cname!r} (classes[{i}])"
        if cname in names:
            raise ObjectSetFileError(f"{where}: field 'name': {cname!r} is given twice")
        bad = sorted(set(entry) - ({"name"} if generator is not None else set(_CLASS_FIELDS)))
        if bad:
            allowed = "only 'name' (the generator draws the class)" if generator is not None else ", ".join(
                _CLASS_FIELDS)
            raise ObjectSetFileError(f"{where}: unknown field(s) {', '.join(map(str, bad))}; allowed: {allowed}")
        if generator is not None:
            drawable = generators[generator]
            if drawable is not None and cname not in drawable:
                raise ObjectSetFileError(f"{where}: field 'name': generator {generator!r} draws only "
                                         f"{', '.join(drawable)}")
        else:
            meshes[cname] = _mesh_class(entry, cname, where, path.parent)
        names.append(cname)
    where = f"object set file {path}"
    centre = _positive(data.get("centre_height_m", 0.05), where, "centre_height_m")
    radius = _positive(data.get("default_radius_m", 0.40), where, "default_radius_m")
    description = str(data.get("description", f"object set {name} ({path})"))
    key = "" if builtin else content_key(data, meshes)
    return ObjectSetSpec(path, name, description, centre, radius, generator, tuple(names), meshes, key)


def _material_files(mesh: Path) -> list[Path]:
    """The .mtl files an OBJ names (``mtllib``) and the texture maps they name, when present."""
    out: list[Path] = []
    for line in mesh.read_text(errors="replace").splitlines():
        if line.startswith("mtllib "):
            mtl = mesh.parent / line.split(None, 1)[1].strip()
            if mtl.is_file():
                out.append(mtl)
                for mline in mtl.read_text(errors="replace").splitlines():
                    parts = mline.split()
                    if parts and parts[0].startswith("map_") and len(parts) > 1 and (mtl.parent / parts[-1]).is_file():
                        out.append(mtl.parent / parts[-1])
    return out


def content_key(data: Mapping[str, object], meshes: Mapping[str, MeshClass]) -> str:
    """SHA-256 of the file's settings and the bytes of every mesh, material and texture it uses."""
    h = hashlib.sha256(json.dumps({k: v for k, v in data.items() if k != "description"}, sort_keys=True,
                                  default=str).encode())
    for cname in sorted(meshes):
        m = meshes[cname]
        for f in [m.mesh, *_material_files(m.mesh), *([m.texture] if m.texture else [])]:
            h.update(f.name.encode())
            h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def _obj_vertices(path: Path) -> np.ndarray:
    rows = [line.split()[1:4] for line in path.read_text(errors="replace").splitlines() if line.startswith("v ")]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def load_mesh(client: int, spec: MeshClass) -> int:
    """Create the mesh class in ``client``: scaled, turned upright, centred on the axis, standing on z = 0."""
    path = spec.mesh
    if not path.exists():
        raise FileNotFoundError(f"mesh {path} of class {spec.name!r} is missing (a pybullet_data mesh: reinstall "
                                "the pybullet package)")
    verts = _obj_vertices(path)
    rot = np.asarray(p.getMatrixFromQuaternion(p.getQuaternionFromEuler(spec.rpy))).reshape(3, 3)
    if spec.extent is not None:
        ext = verts.max(0) - verts.min(0)
        scale = np.asarray(spec.extent) / ext
    else:
        w = verts @ rot.T
        scale = np.full(3, float(spec.size or 0.0) / float(np.max(w.max(0) - w.min(0))))
    w = (verts * scale) @ rot.T
    lo, hi = w.min(0), w.max(0)
    offset = [-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]]
    vid = p.createVisualShape(p.GEOM_MESH, fileName=str(path), meshScale=scale.tolist(), rgbaColor=list(spec.rgba),
                              visualFramePosition=offset, visualFrameOrientation=p.getQuaternionFromEuler(spec.rpy),
                              physicsClientId=client)
    if vid < 0:
        raise RuntimeError(f"pybullet could not load the mesh {path} of class {spec.name!r}")
    body = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vid, physicsClientId=client)
    if spec.texture is not None:
        tid = p.loadTexture(str(spec.texture), physicsClientId=client)
        if tid < 0:
            raise RuntimeError(f"pybullet could not load the texture {spec.texture} of class {spec.name!r}")
        p.changeVisualShape(body, -1, textureUniqueId=tid, rgbaColor=list(spec.rgba), physicsClientId=client)
    return body
