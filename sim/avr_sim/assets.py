"""Generated assets: the cache directory, the textured cup mesh (OBJ with UVs) and textures (PNG).

Everything here is made at run time with numpy/cv2 into the cache directory (the project's one rule,
``avr_nodes.core.cache.default_cache_dir``: ``$AVR_CACHE_DIR``, else ``$XDG_CACHE_HOME/avr``, else
``~/.cache/avr``); files are written atomically (temp file + rename)
so parallel processes never read half a file. ROS-free.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from avr_nodes.core.cache import default_cache_dir

ASSET_VERSION = 1


def resolve_cache_dir(cache_dir: str | os.PathLike[str] | None) -> Path:
    path = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot create the cache directory {path} ({exc}); set $AVR_CACHE_DIR or pass "
                      f"cache_dir= to a writable folder") from exc
    return path


def asset_dir(cache_dir: str | os.PathLike[str] | None) -> Path:
    path = resolve_cache_dir(cache_dir) / f"sim_assets_v{ASSET_VERSION}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_png(path: Path, image: np.ndarray) -> Path:
    """Write an RGB uint8 image as PNG (atomically) unless the file exists."""
    if not path.exists():
        ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
        if not ok:
            raise OSError(f"cv2 could not encode {path.name}")
        _atomic_write_bytes(path, buf.tobytes())
    return path


def write_text(path: Path, text: str) -> Path:
    if not path.exists():
        _atomic_write_bytes(path, text.encode("ascii"))
    return path


# ---------------------------------------------------------------------------------------------- the cup
CUP_RADIUS = 0.04  # m, outer
CUP_WALL = 0.004  # m
CUP_HEIGHT = 0.10  # m
CUP_FLOOR = 0.006  # m
CUP_SEGMENTS = 64
CUP_TEXTURE_SIZE = (512, 1280)  # (rows = height, cols = circumference): aspect of the unrolled wall
# Angular half-width of an imprint (letter/digit) on the wall, degrees; with the visibility threshold of
# objects.CUP_VISIBLE_FRACTION this gives the paper's ~150 degree recognition window per imprint.
CUP_GLYPH_HALF_WIDTH_DEG = 16.0
CUP_GLYPH_HEIGHT_FRACTION = 0.62  # of the wall height
CUP_COLOUR = (235, 235, 228)
CUP_GLYPH_COLOUR = (20, 20, 25)


def cup_obj_text(segments: int = CUP_SEGMENTS) -> str:
    """An open cup: outer wall (u = angle / 360, v = height), rim, inner wall, inner floor, bottom.

    The tiny renderer culls back faces, so every face visible from some side is written with the
    winding that faces that side. Inner faces map to a blank strip of the texture (u ~ 0).
    """
    r_o, r_i, h, f = CUP_RADIUS, CUP_RADIUS - CUP_WALL, CUP_HEIGHT, CUP_FLOOR
    ang = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    c, s = np.cos(ang), np.sin(ang)
    lines = ["# avr generated cup: outer wall UV u = azimuth / 360, v = height / H"]
    verts: list[tuple[float, float, float]] = []
    uvs: list[tuple[float, float]] = []
    normals: list[tuple[float, float, float]] = []

    def v(x: float, y: float, z: float) -> int:
        verts.append((x, y, z))
        return len(verts)

    def t(u: float, w: float) -> int:
        uvs.append((u, w))
        return len(uvs)

    def n(x: float, y: float, z: float) -> int:
        normals.append((x, y, z))
        return len(normals)

    faces: list[tuple[tuple[int, int, int], ...]] = []
    blank = t(0.005, 0.5)
    up, down = n(0, 0, 1), n(0, 0, -1)
    # outer wall
    ob = [v(r_o * c[k], r_o * s[k], 0.0) for k in range(segments + 1)]
    ot = [v(r_o * c[k], r_o * s[k], h) for k in range(segments + 1)]
    tb = [t(k / segments, 0.0) for k in range(segments + 1)]
    tt = [t(k / segments, 1.0) for k in range(segments + 1)]
    on = [n(c[k], s[k], 0.0) for k in range(segments + 1)]
    inn = [n(-c[k], -s[k], 0.0) for k in range(segments + 1)]
    ib = [v(r_i * c[k], r_i * s[k], f) for k in range(segments + 1)]
    it = [v(r_i * c[k], r_i * s[k], h) for k in range(segments + 1)]
    for k in range(segments):
        a, b = k, k + 1
        faces.append(((ob[a], tb[a], on[a]), (ob[b], tb[b], on[b]), (ot[b], tt[b], on[b])))
        faces.append(((ob[a], tb[a], on[a]), (ot[b], tt[b], on[b]), (ot[a], tt[a], on[a])))
        # inner wall, seen from the axis
        faces.append(((ib[a], blank, inn[a]), (it[b], blank, inn[b]), (ib[b], blank, inn[b])))
        faces.append(((ib[a], blank, inn[a]), (it[a], blank, inn[a]), (it[b], blank, inn[b])))
        # rim
        faces.append(((it[a], blank, up), (ot[a], blank, up), (ot[b], blank, up)))
        faces.append(((it[a], blank, up), (ot[b], blank, up), (it[b], blank, up)))
    fc, bc = v(0.0, 0.0, f), v(0.0, 0.0, 0.0)
    fl = [v(r_i * c[k], r_i * s[k], f) for k in range(segments + 1)]
    for k in range(segments):
        faces.append(((fc, blank, up), (fl[k], blank, up), (fl[k + 1], blank, up)))
        faces.append(((bc, blank, down), (ob[k + 1], blank, down), (ob[k], blank, down)))
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in verts]
    lines += [f"vt {u:.6f} {w:.6f}" for u, w in uvs]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in normals]
    lines += ["f " + " ".join(f"{a}/{b}/{cn}" for a, b, cn in face) for face in faces]
    return "\n".join(lines) + "\n"


def _glyph(text: str, rows: int, cols: int) -> np.ndarray:
    """A mask (rows, cols) of ``text`` drawn with cv2.putText, scaled to fill the box."""
    font, thick = cv2.FONT_HERSHEY_DUPLEX, 6
    (tw, th), base = cv2.getTextSize(text, font, 4.0, thick)
    canvas = np.zeros((th + base + 2 * thick, tw + 2 * thick), np.uint8)
    cv2.putText(canvas, text, (thick, th + thick), font, 4.0, 255, thick, cv2.LINE_AA)
    ys, xs = np.nonzero(canvas > 0)
    crop = canvas[ys.min(): ys.max() + 1, xs.min(): xs.max() + 1]
    return cv2.resize(crop, (cols, rows), interpolation=cv2.INTER_AREA)


def cup_texture(letter: str, digit: str) -> np.ndarray:
    """The unrolled cup wall (rows = height from the top, cols = azimuth 0..360): ``letter`` centred at
    azimuth 90 degrees, ``digit`` at 270 degrees (either may be empty for a blank side)."""
    rows, cols = CUP_TEXTURE_SIZE
    img = np.empty((rows, cols, 3), np.uint8)
    img[:] = CUP_COLOUR
    g_rows = int(round(CUP_GLYPH_HEIGHT_FRACTION * rows))
    g_cols = int(round(2 * CUP_GLYPH_HALF_WIDTH_DEG / 360.0 * cols))
    top = (rows - g_rows) // 2
    for text, centre_deg in ((letter, 90.0), (digit, 270.0)):
        if not text:
            continue
        mask = _glyph(text, g_rows, g_cols).astype(np.float32) / 255.0
        c0 = int(round(centre_deg / 360.0 * cols)) - g_cols // 2
        region = img[top: top + g_rows, c0: c0 + g_cols].astype(np.float32)
        ink = np.array(CUP_GLYPH_COLOUR, np.float32)
        img[top: top + g_rows, c0: c0 + g_cols] = (region * (1 - mask[..., None]) + ink * mask[..., None]).astype(np.uint8)
    return img


def cup_mesh_path(cache_dir: str | os.PathLike[str] | None) -> Path:
    return write_text(asset_dir(cache_dir) / f"cup_{CUP_SEGMENTS}.obj", cup_obj_text())


def cup_texture_path(cache_dir: str | os.PathLike[str] | None, letter: str, digit: str) -> Path:
    name = f"cup_tex_{letter or '-'}{digit or '-'}_{CUP_GLYPH_HALF_WIDTH_DEG:g}.png"
    path = asset_dir(cache_dir) / name
    if not path.exists():
        write_png(path, cup_texture(letter, digit))  # row 0 = top of the wall (v = 1): glyphs read upright
    return path


# ------------------------------------------------------------------------------------- background textures
def clutter_texture(kind: str, seed: int, size: int = 256) -> np.ndarray:
    """A seeded clutter texture: 'mild' = low-contrast soft blobs, 'heavy' = saturated shapes and stripes."""
    rng = np.random.default_rng(seed)
    if kind == "mild":
        base = rng.normal(0.0, 1.0, (size // 16, size // 16, 3))
        img = cv2.resize(base, (size, size), interpolation=cv2.INTER_CUBIC)
        img = 150.0 + 22.0 * img
        return np.clip(img, 0, 255).astype(np.uint8)
    if kind == "heavy":
        img = np.empty((size, size, 3), np.uint8)
        img[:] = rng.integers(0, 256, 3)
        for _ in range(60):
            colour = tuple(int(x) for x in rng.integers(0, 256, 3))
            x, y = (int(v) for v in rng.integers(0, size, 2))
            r = int(rng.integers(size // 40, size // 8))
            shape = rng.integers(0, 3)
            if shape == 0:
                cv2.circle(img, (x, y), r, colour, -1)
            elif shape == 1:
                cv2.rectangle(img, (x - r, y - r // 2), (x + r, y + r // 2), colour, -1)
            else:
                x2, y2 = (int(v) for v in rng.integers(0, size, 2))
                cv2.line(img, (x, y), (x2, y2), colour, max(2, r // 4))
        return img
    raise ValueError(f"clutter texture kind must be 'mild' or 'heavy', got {kind!r}")


def clutter_texture_path(cache_dir: str | os.PathLike[str] | None, kind: str, seed: int) -> Path:
    return write_png(asset_dir(cache_dir) / f"clutter_{kind}_{seed}.png", clutter_texture(kind, seed))


def quad_obj_text() -> str:
    """A unit square in the x-y plane facing +z, UVs covering the texture once."""
    return ("# avr generated textured quad\n"
            "v -0.5 -0.5 0\nv 0.5 -0.5 0\nv 0.5 0.5 0\nv -0.5 0.5 0\n"
            "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
            "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")


def quad_mesh_path(cache_dir: str | os.PathLike[str] | None) -> Path:
    return write_text(asset_dir(cache_dir) / "quad.obj", quad_obj_text())
