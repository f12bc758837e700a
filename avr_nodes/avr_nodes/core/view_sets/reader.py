"""Reading a view set: a folder of photographs with known poses (paper 6.3: the model and the episodes from
recorded images instead of rendered ones). ROS-free.

Two layouts:

- **COIL** (a folder): ``obj<N>__<angle>.png`` (COIL-20 / COIL-100 file names), one class per object
  (``obj<N>``), the angle the azimuth in degrees (1-D: a turntable, the camera at one elevation).
- **Manifest** (a ``.csv`` or ``.yaml`` file, or a folder holding ``manifest.csv`` / ``manifest.yaml``): one row
  per image with ``file`` (relative to the manifest's folder), ``class``, ``azimuth``, optional ``elevation``
  (needed in 2-D) and optional camera intrinsics ``fx, fy, cx, cy`` (pixels; all four or none). A YAML manifest is
  a list of such mappings or ``{intrinsics: {fx, fy, cx, cy}, views: [...]}`` (the intrinsics of every view that
  gives none).

Every image becomes the model's input (:class:`ImageRule`): with intrinsics, the window of the scenario's field
of view is cut out around the principal point and resized (``core.camera_input.to_model_input``, the rule of a
camera in the graph); without, the largest centred window of the scenario's aspect ratio is cut out and resized
(area interpolation). Colour is turned into grey by the luminance weights (mono8, what the model uses).
``ViewSet.intrinsics`` are those of the model-sized images: a view's own intrinsics carried through its crop and
resize (the crop's pixel edges are whole pixels, so they differ slightly from the scenario's field of view), NaN
for a view without intrinsics (its field of view is taken to be the scenario's).

Errors are one line naming the file and the fix (:class:`ViewSetError`): a missing path or image, an unreadable
image, a pose outside the pose space, two views of a class at the same pose, a class with too few views.
"""
from __future__ import annotations

import csv
import hashlib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from .. import camera_input
from ..angles import wrap_signed

__all__ = ["COIL_PATTERN", "MANIFEST_NAMES", "MIN_VIEWS", "ImageRule", "ViewSet", "ViewSetError", "model_intrinsics",
           "read_view_set"]

#: COIL file names: ``obj<N>__<angle>.png`` (the angle in degrees)
COIL_PATTERN = re.compile(r"^obj(\d+)__(\d+(?:\.\d+)?)\.png$", re.IGNORECASE)
#: manifest files a view-set folder may hold instead of COIL names
MANIFEST_NAMES = ("manifest.yaml", "manifest.yml", "manifest.csv")
#: the fewest views a class may have (a model view and a test view)
MIN_VIEWS = 2
#: how far (degrees) a view's elevation may lie from a 1-D scenario's fixed elevation
ELEVATION_TOLERANCE_DEG = 5.0
_INTRINSICS = ("fx", "fy", "cx", "cy")


class ViewSetError(ValueError):
    """A view set that cannot be used; the message names the file and what to do."""


@dataclass(frozen=True)
class ImageRule:
    """What every view becomes: ``width x height`` mono8 with vertical field of view ``fov_deg`` (the scenario's);
    ``dims`` of the poses, the elevation band (2-D) and the fixed elevation (1-D)."""

    width: int
    height: int
    fov_deg: float
    dims: int = 1
    elevation_range: tuple[float, float] = (10.0, 80.0)
    fixed_elevation_deg: float = 20.0


@dataclass(frozen=True, eq=False)  # compared (and cached) by identity: it holds arrays
class ViewSet:
    """The views of a view set: ``images`` (N, H, W) mono8, ``classes`` (N,) indices into ``class_names``,
    ``poses`` (N, D) degrees, ``files`` the image paths; ``source`` the folder or manifest, ``layout`` "coil" or
    "manifest", ``digest`` a SHA-256 of every file's bytes, class and pose (it keys the models built from it);
    ``intrinsics`` (N, 4) fx, fy, cx, cy of each model-sized image (pixels; NaN: none given, module doc)."""

    source: Path
    layout: str
    class_names: tuple[str, ...]
    classes: np.ndarray
    poses: np.ndarray
    images: np.ndarray
    files: tuple[Path, ...]
    digest: str
    intrinsics: np.ndarray

    def of_class(self, c: int) -> np.ndarray:
        """Indices of class ``c``'s views."""
        return np.flatnonzero(self.classes == c)


@dataclass(frozen=True)
class _Row:
    where: str  # "manifest M line N" or the file, for messages
    file: Path
    class_name: str
    pose: tuple[float, ...]
    intrinsics: tuple[float, float, float, float] | None


def _number(value: object, what: str, where: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ViewSetError(f"{where}: {what} {value!r} is not a number; give it in degrees") from None
    if not math.isfinite(v):
        raise ViewSetError(f"{where}: {what} {value!r} is not finite; give it in degrees")
    return v


def _pose(azimuth: object, elevation: object, rule: ImageRule, where: str) -> tuple[float, ...]:
    """The pose of a row, checked against the pose space (ViewSetError naming the row and the fix)."""
    az = _number(azimuth, "azimuth", where)
    if not 0.0 <= az < 360.0:
        raise ViewSetError(f"{where}: azimuth {az:g} lies outside the pose space [0, 360) degrees; give azimuths in "
                           "[0, 360)")
    el = None if elevation in (None, "") else _number(elevation, "elevation", where)
    if rule.dims == 1:
        if el is not None and abs(el - rule.fixed_elevation_deg) > ELEVATION_TOLERANCE_DEG:
            raise ViewSetError(f"{where}: elevation {el:g} lies outside the 1-D pose space (the scenario's "
                               f"fixed_elevation_deg {rule.fixed_elevation_deg:g} +- {ELEVATION_TOLERANCE_DEG:g}); "
                               "set fixed_elevation_deg to the views' elevation or use dims: 2")
        return (az,)
    lo, hi = rule.elevation_range
    if el is None:
        raise ViewSetError(f"{where}: no elevation, but the scenario has dims 2; give every view an elevation (a "
                           "manifest's elevation column) or use dims: 1")
    if not lo - 1e-9 <= el <= hi + 1e-9:
        raise ViewSetError(f"{where}: elevation {el:g} lies outside the scenario's band [{lo:g}, {hi:g}] degrees; fix "
                           "the elevation or the scenario's elevation_min_deg / elevation_max_deg")
    return (az, el)


def _intrinsics(entry: Mapping[str, Any], where: str,
                default: tuple[float, float, float, float] | None) -> tuple[float, float, float, float] | None:
    given = [k for k in _INTRINSICS if entry.get(k) not in (None, "")]
    if not given:
        return default
    if len(given) != len(_INTRINSICS):
        missing = [k for k in _INTRINSICS if k not in given]
        raise ViewSetError(f"{where}: intrinsics {', '.join(given)} without {', '.join(missing)}; give all of fx, fy, "
                           "cx, cy (pixels) or none")
    fx, fy, cx, cy = (_number(entry[k], k, where) for k in _INTRINSICS)
    return (fx, fy, cx, cy)


def _coil_rows(folder: Path, rule: ImageRule) -> list[_Row]:
    if rule.dims != 1:
        raise ViewSetError(f"view set {folder} is in the COIL layout (azimuth only) but the scenario has dims 2; use "
                           "dims: 1 or a manifest with an elevation column")
    rows = []
    for path in sorted(folder.iterdir()):
        m = COIL_PATTERN.match(path.name)
        if m and path.is_file():
            rows.append(_Row(str(path), path, f"obj{int(m.group(1))}", _pose(m.group(2), None, rule, str(path)), None))
    if not rows:
        raise ViewSetError(f"view set folder {folder} holds no obj<N>__<angle>.png image (COIL layout) and no "
                           f"{' / '.join(MANIFEST_NAMES)}; name the images so or write a manifest "
                           "(docs/your-objects.md)")
    return rows


def _manifest_entries(path: Path) -> tuple[list[Mapping[str, Any]], Mapping[str, Any]]:
    """The rows of a manifest (mappings) and its default intrinsics."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ViewSetError(f"manifest {path} cannot be read ({exc}); fix or replace it") from None
    if path.suffix.lower() == ".csv":
        reader = csv.DictReader(text.splitlines())
        columns = [c.strip() for c in (reader.fieldnames or [])]
        for col in ("file", "class", "azimuth"):
            if col not in columns:
                raise ViewSetError(f"manifest {path}: no column {col!r} (the columns are file, class, azimuth[, "
                                   "elevation][, fx, fy, cx, cy]); add it to the header line")
        return [{(k or "").strip(): (v or "").strip() for k, v in r.items()} for r in reader], {}
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ViewSetError(f"manifest {path} is not valid YAML ({' '.join(str(exc).split())}); fix it") from None
    defaults: Mapping[str, Any] = {}
    if isinstance(data, dict):
        defaults = data.get("intrinsics") or {}
        data = data.get("views")
    if not isinstance(data, list) or not all(isinstance(e, dict) for e in data) or not isinstance(defaults, dict):
        raise ViewSetError(f"manifest {path} must be a list of views {{file, class, azimuth[, elevation]}} or "
                           "{intrinsics: {fx, fy, cx, cy}, views: [...]}; fix its layout")
    return data, defaults


def _manifest_rows(path: Path, rule: ImageRule) -> list[_Row]:
    entries, defaults = _manifest_entries(path)
    yaml_file = path.suffix.lower() != ".csv"
    default = _intrinsics(defaults, f"manifest {path}: intrinsics", None) if defaults else None
    rows = []
    for i, entry in enumerate(entries):
        where = f"manifest {path} " + (f"view {i + 1}" if yaml_file else f"line {i + 2}")
        for key in ("file", "class", "azimuth"):
            if entry.get(key) in (None, ""):
                raise ViewSetError(f"{where}: no {key}; every view needs file, class and azimuth")
        file = (path.parent / str(entry["file"])).resolve()
        if not file.is_file():
            raise ViewSetError(f"{where}: image {file} does not exist; fix the path (relative to {path.parent}) or "
                               "remove the view")
        rows.append(_Row(where, file, str(entry["class"]),
                         _pose(entry["azimuth"], entry.get("elevation"), rule, where),
                         _intrinsics(entry, where, default)))
    if not rows:
        raise ViewSetError(f"manifest {path} lists no view; add one row per image")
    return rows


def _grey(image: Image.Image) -> np.ndarray:
    """A PIL image as uint8 (H, W) grey or (H, W, 3) RGB (other modes converted)."""
    if image.mode in ("I;16", "I;16B", "I;16L", "I"):  # 16/32-bit grey: the top byte
        a = np.asarray(image, dtype=np.float64)
        top = 65535.0 if image.mode.startswith("I;16") or a.max() > 255 else 255.0
        return np.clip(np.rint(a * 255.0 / top), 0, 255).astype(np.uint8)
    if image.mode == "L":
        return np.asarray(image, dtype=np.uint8)
    return np.asarray(image.convert("RGB"), dtype=np.uint8)


def model_intrinsics(camera: camera_input.Intrinsics, rule: ImageRule) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of the model-sized image cut from ``camera``'s frame (``camera_input.crop_window``, then
    resized to ``rule``'s size; pixel centres at integer coordinates, as the area resize maps them)."""
    model = camera_input.ModelInput(rule.width, rule.height, rule.fov_deg)
    x0, y0, x1, y1 = camera_input.crop_window(camera, model)
    sx, sy = rule.width / (x1 - x0), rule.height / (y1 - y0)
    return (camera.fx * sx, camera.fy * sy, (camera.cx - x0 + 0.5) * sx - 0.5, (camera.cy - y0 + 0.5) * sy - 0.5)


def _to_model(image: np.ndarray, row: _Row, rule: ImageRule) -> tuple[np.ndarray, tuple[float, ...]]:
    """One photograph as the model's input (module doc): cropped, resized, mono8; and its intrinsics (NaN:
    none given)."""
    model = camera_input.ModelInput(rule.width, rule.height, rule.fov_deg)
    h, w = image.shape[:2]
    if row.intrinsics is not None:
        camera = camera_input.Intrinsics(w, h, *row.intrinsics)
        try:
            camera_input.check_intrinsics(camera, model)
        except ValueError as exc:
            raise ViewSetError(f"{row.where}: image {row.file}: {exc}") from None
        return (camera_input.to_model_input(image, "rgb8" if image.ndim == 3 else "mono8", camera, model),
                model_intrinsics(camera, rule))
    aspect = rule.width / rule.height
    cw, ch = (w, int(round(w / aspect))) if w / h < aspect else (int(round(h * aspect)), h)
    x0, y0 = (w - cw) // 2, (h - ch) // 2
    img = image[y0:y0 + ch, x0:x0 + cw]
    if img.shape[:2] != (rule.height, rule.width):
        img = cv2.resize(img, (rule.width, rule.height), interpolation=cv2.INTER_AREA)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(img, dtype=np.uint8), (math.nan,) * 4


def _read(row: _Row, rule: ImageRule, digest: Any) -> tuple[np.ndarray, tuple[float, ...]]:
    try:
        data = row.file.read_bytes()
        with Image.open(row.file) as im:
            im.load()
            image = _grey(im)
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise ViewSetError(f"{row.where}: image {row.file} cannot be read ({' '.join(str(exc).split())[:120]}); "
                           "replace it with a readable PNG / JPEG or remove it") from None
    if min(image.shape[:2]) < 2:
        raise ViewSetError(f"{row.where}: image {row.file} is {image.shape[1]}x{image.shape[0]} pixels; give a "
                           "photograph of at least 2x2")
    digest.update(f"{row.file.name}|{row.class_name}|{row.pose}|{row.intrinsics}|".encode())
    digest.update(hashlib.sha256(data).digest())
    return _to_model(image, row, rule)


def _same_pose(a: Sequence[float], b: Sequence[float]) -> bool:
    return abs(float(wrap_signed(a[0] - b[0]))) < 1e-6 and all(abs(x - y) < 1e-6 for x, y in zip(a[1:], b[1:]))


def _check_rows(rows: Sequence[_Row], source: Path, min_views: int) -> tuple[str, ...]:
    """The class names (COIL: by object number; manifest: in order of appearance) after the duplicate and the
    too-few checks."""
    names: list[str] = []
    by_class: dict[str, list[_Row]] = {}
    for r in rows:
        if r.class_name not in by_class:
            names.append(r.class_name)
        by_class.setdefault(r.class_name, []).append(r)
    for name, views in by_class.items():
        ordered = sorted(views, key=lambda r: r.pose)
        for a, b in zip(ordered, [*ordered[1:], ordered[0]]):
            if a is not b and _same_pose(a.pose, b.pose):
                raise ViewSetError(f"view set {source}: class {name} has two views at the same pose "
                                   f"{', '.join(f'{v:g}' for v in a.pose)}: {a.file} and {b.file}; remove one")
        if len(views) < min_views:
            raise ViewSetError(f"view set {source}: class {name} has {len(views)} view(s) ({views[0].file}); a class "
                               f"needs at least {min_views} (model views and test views); add views or remove it")
    if all(COIL_PATTERN.match(n + "__0.png") for n in names):
        names.sort(key=lambda n: int(n[3:]))
    return tuple(names)


def read_view_set(path: str | Path, rule: ImageRule, min_views: int = MIN_VIEWS) -> ViewSet:
    """The view set at ``path`` (a COIL folder, a manifest, or a folder with a manifest) as the model's input of
    ``rule``; ViewSetError (one line naming the file and the fix) when it cannot be used."""
    source = Path(path).expanduser()
    if not source.exists():
        raise ViewSetError(f"view set {source} does not exist; give a folder of obj<N>__<angle>.png images (COIL "
                           "layout) or a manifest (.csv / .yaml) of file, class, azimuth[, elevation]")
    if source.is_dir():
        manifest = next((source / n for n in MANIFEST_NAMES if (source / n).is_file()), None)
        layout, rows = ("manifest", _manifest_rows(manifest, rule)) if manifest else ("coil", _coil_rows(source, rule))
    elif source.suffix.lower() in (".csv", ".yaml", ".yml"):
        layout, rows = "manifest", _manifest_rows(source, rule)
    else:
        raise ViewSetError(f"view set {source} is neither a folder nor a manifest (.csv / .yaml); give one of them")
    names = _check_rows(rows, source, min_views)
    digest = hashlib.sha256(f"{rule.width}x{rule.height}|{rule.fov_deg}".encode())
    read = [_read(r, rule, digest) for r in rows]
    images = np.stack([image for image, _ in read])
    index = {n: i for i, n in enumerate(names)}
    return ViewSet(source=source.resolve(), layout=layout, class_names=names,
                   classes=np.array([index[r.class_name] for r in rows], dtype=np.int64),
                   poses=np.array([r.pose for r in rows], dtype=np.float64).reshape(len(rows), rule.dims),
                   images=images, files=tuple(r.file for r in rows), digest=digest.hexdigest(),
                   intrinsics=np.array([k for _, k in read], dtype=np.float64).reshape(len(rows), 4))
