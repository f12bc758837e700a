"""The paper's three object sets (section 6), built in a pybullet client. ROS-free.

Every object stands on the table top (z = 0) centred on the turntable axis (x = y = 0), its front
(azimuth 0) facing +x. Azimuth is measured counter-clockwise about +z from +x in the object frame, so
a camera at azimuth 90 degrees sits on the object's +y side.

- ``cups``: A1, A2, B1, B2 -- identical cups, a letter (A/B) centred at azimuth 90, a digit (1/2) at
  270; each imprint is recognisable over about 150 degrees (``CUP_WINDOW_DEG``), so a random view shows
  one with probability 300/360 = 5/6.
- ``figures``: one toy figure built from primitives in four variants: ``bare``, ``quiver`` (a flat quiver on
  its back), ``lamp`` (a flat lantern on its front), ``quiver_lamp``; each item shows only from its own half
  of the hemisphere, neither edge-on from the left or right (``figure_parts``).
- ``objects10``: ten pybullet_data meshes with distinct shapes and colours, scaled to ~11 cm.

Each set is a YAML file (``avr_sim/object_sets/<name>.yaml``, schema in ``avr_sim.object_files``): objects10
lists its meshes; cups and figures name their ``generator`` (the code below). ``OBJECT_SETS`` maps the built-in
names to sets; ``object_set(name_or_path)`` returns a built-in set or reads a user's file.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pybullet as p

from . import assets
from .object_files import ObjectSetFileError, ObjectSetSpec, load_mesh, parse_object_set_file

CUP_WINDOW_DEG = 150.0  # each imprint is recognisable over this azimuth window (paper 6.1)
# An imprint counts as visible (recognisable) when at least this fraction of its frontal pixel count shows.
CUP_VISIBLE_FRACTION = 0.10

Part = tuple[dict, Sequence[float], Sequence[float]]  # (createVisualShape kwargs, position, euler rpy)


def _compound(client: int, parts: Sequence[Part]) -> int:
    """One multibody without mass or collision whose base and fixed links carry the parts' visuals."""
    vis = []
    for kwargs, _, _ in parts:
        vid = p.createVisualShape(physicsClientId=client, **kwargs)
        if vid < 0:
            raise RuntimeError(f"pybullet could not create the visual shape {kwargs}")
        vis.append(vid)
    pos = [list(map(float, q)) for _, q, _ in parts]
    orn = [p.getQuaternionFromEuler(list(map(float, e))) for _, _, e in parts]
    n = len(parts) - 1
    return p.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=vis[0],
        basePosition=[0, 0, 0], baseOrientation=[0, 0, 0, 1],
        baseInertialFramePosition=[0, 0, 0],
        linkMasses=[0.0] * n, linkCollisionShapeIndices=[-1] * n, linkVisualShapeIndices=vis[1:],
        linkPositions=pos[1:], linkOrientations=orn[1:],
        linkInertialFramePositions=[[0, 0, 0]] * n, linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
        linkParentIndices=[0] * n, linkJointTypes=[p.JOINT_FIXED] * n, linkJointAxis=[[0, 0, 1]] * n,
        physicsClientId=client,
    ) if n > 0 else p.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=vis[0],
        basePosition=pos[0], baseOrientation=orn[0], physicsClientId=client)


def _with_frame(parts: Sequence[Part]) -> list[Part]:
    """Make the base part's pose a visual frame offset so the body origin stays at (0, 0, 0)."""
    kwargs, pos, rpy = parts[0]
    base = dict(kwargs, visualFramePosition=list(pos), visualFrameOrientation=p.getQuaternionFromEuler(list(rpy)))
    return [(base, (0, 0, 0), (0, 0, 0)), *parts[1:]]


@dataclass(frozen=True)
class ObjectSet:
    """A named set of objects (classes) and how to load each into a pybullet client."""

    name: str
    class_names: tuple[str, ...]
    centre_height: float  # m above the table: the hemisphere centre / optical-axis target
    default_radius: float  # m: camera distance from the hemisphere centre
    description: str
    _loader: Callable[[int, str, Path], int] = field(repr=False, compare=False)
    extra_names: tuple[str, ...] = ()  # loadable diagnostics variants (e.g. the blank cup), not classes
    # Bump when the set's geometry changes what an image looks like: it enters the render cache key
    # (avr_sim.views.ModelViewRenderer.settings) when > 0, so 0 leaves the other sets' keys as they were.
    geometry_version: int = 0
    # A set from a user's file: SHA-256 of its settings and mesh / texture bytes (enters the render cache key
    # when not empty); the built-in sets have none (their geometry is versioned by the code).
    content_key: str = ""
    source: str = ""  # the YAML file the set was read from

    def check_class(self, class_name: str) -> str:
        if class_name not in self.class_names and class_name not in self.extra_names:
            raise ValueError(f"object {class_name!r} is not in object set {self.name!r}; choose one of "
                             f"{list(self.class_names)}")
        return class_name

    def class_index(self, class_name: str) -> int:
        self.check_class(class_name)
        return self.class_names.index(class_name)

    def load(self, client: int, class_name: str, cache_dir: str | os.PathLike[str] | None = None) -> int:
        """Create the object in ``client`` at the origin (yaw 0); return its body id."""
        self.check_class(class_name)
        return self._loader(client, class_name, assets.asset_dir(cache_dir))


# ------------------------------------------------------------------------------------------------- cups
def _load_cup(client: int, class_name: str, adir: Path) -> int:
    letter, digit = ("", "") if class_name == "blank" else (class_name[0], class_name[1])
    if class_name.startswith("only_"):  # diagnostics: one imprint alone
        text = class_name[5:]
        letter, digit = (text, "") if text.isalpha() else ("", text)
    mesh = assets.cup_mesh_path(adir)
    tex = assets.cup_texture_path(adir, letter, digit)
    vid = p.createVisualShape(p.GEOM_MESH, fileName=str(mesh), meshScale=[1, 1, 1], rgbaColor=[1, 1, 1, 1],
                              physicsClientId=client)
    body = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vid, physicsClientId=client)
    tid = p.loadTexture(str(tex), physicsClientId=client)
    if tid < 0:
        raise RuntimeError(f"pybullet could not load the cup texture {tex}")
    p.changeVisualShape(body, -1, textureUniqueId=tid, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    return body



# ---------------------------------------------------------------------------------------------- figures
_SKIN = [0.95, 0.78, 0.62, 1]
_SHIRT = [0.2, 0.45, 0.8, 1]
_TROUSERS = [0.25, 0.25, 0.3, 1]
_BROWN = [0.5, 0.3, 0.12, 1]
_HAIR = [0.3, 0.18, 0.08, 1]
_QUIVER = [0.92, 0.78, 0.5, 1]  # light tan: far from the shirt's grey level in mono8 images
_ARROWS = [0.15, 0.08, 0.03, 1]
_LANTERN = [1.0, 0.9, 0.25, 1]
_FRAME = [0.1, 0.1, 0.1, 1]


def _box(half, rgba) -> dict:
    return {"shapeType": p.GEOM_BOX, "halfExtents": list(half), "rgbaColor": list(rgba)}


def _cyl(radius, length, rgba) -> dict:
    return {"shapeType": p.GEOM_CYLINDER, "radius": radius, "length": length, "rgbaColor": list(rgba)}


def _sph(radius, rgba) -> dict:
    return {"shapeType": p.GEOM_SPHERE, "radius": radius, "rgbaColor": list(rgba)}


# Geometry 3's items: a plate whose front is 0.5 mm proud of the torso's face (x = +-0.016), and its details
# (arrows, frame) 1.1 mm proud; x of their centres on the +x side.
_PLATE_X = 0.01595
_DETAIL_X = 0.0168


def _item(sx: float, rgba, details: Sequence[tuple[dict, float, float, float]]) -> list[Part]:
    """An item on the torso's front (``sx`` +1) or back (-1): its plate, then each (shape, y, z, roll) detail."""
    plate: Part = (_box((0.00055, 0.0155, 0.0225), rgba), (sx * _PLATE_X, 0, 0.083), (0, 0, 0))
    return [plate, *((shape, (sx * _DETAIL_X, y, z), (roll, 0, 0)) for shape, y, z, roll in details)]


def figure_parts(quiver: bool, lamp: bool) -> list[Part]:
    """The toy figure (about 15 cm tall, facing +x): legs, body, arms, head, optional quiver/lamp.

    Geometry version 3: the items are flat plates on the torso's back and front (3.1 cm wide, 4.5 cm tall,
    0.5 mm proud of the torso, their arrows and frame 1.1 mm): the quiver (light tan with two dark arrows) on
    the back, the lantern (bright yellow, dark frame) on the front. Each shows from its own half of the
    hemisphere (roughly |azimuth - 180| < 90 for the quiver, |azimuth| < 90 for the lantern), fading towards
    the figure's left and right where it is seen edge-on, so one view shows at most one item: the Bayes
    classifier that knows the pose names the class from one view about half the time
    (tools/quality/figures_ceiling.py).
    """
    parts: list[Part] = [
        (_box((0.016, 0.026, 0.028), _SHIRT), (0, 0, 0.083), (0, 0, 0)),  # torso (base): x in +-0.016
        (_cyl(0.011, 0.055, _TROUSERS), (0, 0.013, 0.0275), (0, 0, 0)),  # legs
        (_cyl(0.011, 0.055, _TROUSERS), (0, -0.013, 0.0275), (0, 0, 0)),
        (_box((0.02, 0.012, 0.004), [0.1, 0.1, 0.1, 1]), (0.006, 0.013, 0.004), (0, 0, 0)),  # shoes
        (_box((0.02, 0.012, 0.004), [0.1, 0.1, 0.1, 1]), (0.006, -0.013, 0.004), (0, 0, 0)),
        (_cyl(0.008, 0.05, _SHIRT), (0, 0.035, 0.082), (0, 0, 0)),  # arms
        (_cyl(0.008, 0.05, _SHIRT), (0, -0.035, 0.082), (0, 0, 0)),
        (_sph(0.008, _SKIN), (0, 0.035, 0.054), (0, 0, 0)),  # hands
        (_sph(0.008, _SKIN), (0, -0.035, 0.054), (0, 0, 0)),
        (_sph(0.021, _SKIN), (0, 0, 0.132), (0, 0, 0)),  # head
        (_sph(0.0215, _HAIR), (-0.004, 0, 0.137), (0, 0, 0)),  # hair (back of the head)
        (_sph(0.004, [0.05, 0.05, 0.05, 1]), (0.019, 0.008, 0.136), (0, 0, 0)),  # eyes
        (_sph(0.004, [0.05, 0.05, 0.05, 1]), (0.019, -0.008, 0.136), (0, 0, 0)),
    ]
    if quiver:  # on the back (-x): two arrows on the plate
        parts += _item(-1.0, _QUIVER, [(_box((0.0003, 0.003, 0.02), _ARROWS), y, 0.083, roll)
                                       for y, roll in ((0.006, 0.35), (-0.006, -0.35))])
    if lamp:  # on the front (+x): the lantern glass, its lid and base
        parts += _item(1.0, _LANTERN, [(_box((0.0003, 0.0155, 0.0035), _FRAME), 0, z, 0) for z in (0.101, 0.065)])
    return _with_frame(parts)


# The figures' geometry version: part of the render cache key (ObjectSet.geometry_version). 1 was the
# figure with a protruding quiver and a lamp in the hand (visible from most of the hemisphere); 2 had the
# items at the bottom of 1-cm recesses (each showed over about 130 degrees of azimuth, and the pose-knowing
# one-view ceiling was 42 %, below the paper's measured 44-46 %).
FIGURES_GEOMETRY_VERSION = 3


FIGURE_VARIANTS = {"bare": (False, False), "quiver": (True, False), "lamp": (False, True), "quiver_lamp": (True, True)}


def _load_figure(client: int, class_name: str, adir: Path) -> int:
    quiver, lamp = FIGURE_VARIANTS[class_name]
    return _compound(client, figure_parts(quiver, lamp))




# ------------------------------------------------------------------------------------------- the sets
#: the code-drawn sets a set file may name as its ``generator``: (loader, the class names it draws (None: any
#: letter + digit), diagnostics variants, geometry version)
GENERATORS: dict[str, tuple[Callable[[int, str, Path], int], tuple[str, ...] | None, tuple[str, ...], int]] = {
    "cups": (_load_cup, None, ("blank", "only_A", "only_B", "only_1", "only_2"), 0),
    "figures": (_load_figure, tuple(FIGURE_VARIANTS), (), FIGURES_GEOMETRY_VERSION),
}
#: the built-in sets' files (package data of avr_sim)
BUILTIN_DIR = Path(__file__).resolve().parent / "object_sets"
BUILTIN_NAMES = ("cups", "figures", "objects10")


def _cup_names(spec: ObjectSetSpec) -> None:
    for name in spec.class_names:  # the cup draws a letter and a digit: "A1"
        if not (len(name) == 2 and name[0].isalpha() and name[1].isdigit()):
            raise ObjectSetFileError(f"object set file {spec.source}: class {name!r}: field 'name': generator 'cups' "
                                     "draws names of a letter and a digit (e.g. A1)")


def load_object_set_file(path: str | os.PathLike[str], builtin: bool = False) -> ObjectSet:
    """The object set of a YAML file (``avr_sim.object_files``; ObjectSetFileError naming the file, the class and
    the field)."""
    spec = parse_object_set_file(path, {k: v[1] for k, v in GENERATORS.items()}, builtin=builtin)
    if spec.generator is not None:
        loader, _, extra, version = GENERATORS[spec.generator]
        if spec.generator == "cups":
            _cup_names(spec)
    else:
        meshes = dict(spec.meshes)

        def loader(client: int, class_name: str, adir: Path) -> int:
            return load_mesh(client, meshes[class_name])
        extra, version = (), 0
    return ObjectSet(name=spec.name, class_names=spec.class_names, centre_height=spec.centre_height,
                     default_radius=spec.default_radius, description=spec.description, _loader=loader,
                     extra_names=extra, geometry_version=version, content_key=spec.content_key,
                     source=str(spec.source))


OBJECT_SETS: dict[str, ObjectSet] = {n: load_object_set_file(BUILTIN_DIR / f"{n}.yaml", builtin=True)
                                     for n in BUILTIN_NAMES}
CUPS, FIGURES, OBJECTS10_SET = (OBJECT_SETS[n] for n in BUILTIN_NAMES)


def object_set(name_or_path: str | os.PathLike[str]) -> ObjectSet:
    """A built-in object set by name (``OBJECT_SETS``: cups, figures, objects10) or the set of a YAML file."""
    text = str(name_or_path)
    if text in OBJECT_SETS:
        return OBJECT_SETS[text]
    if text.endswith((".yaml", ".yml")) or os.sep in text or "/" in text:
        return load_object_set_file(text)
    raise ValueError(f"unknown object set {text!r}; choose one of {sorted(OBJECT_SETS)} or give the path of an "
                     "object set YAML file (docs/your-objects.md)")
