"""Write a small SYNTHETIC view set in the COIL layout, rendered by the simulator: a stand-in for photographs.

    .venv/bin/python tools/make_view_set.py --out view_sets/blocks_synthetic
        [--object-set tests/objects/data/blocks.yaml] [--step 5] [--size 32] [--background mild] [--noise 2]
        [--lighting 0.2] [--flicker 0] [--seed 0]

Every class of the object set is rendered alone (``avr_sim.views.ModelViewRenderer``) from ``360 / step`` azimuths
at one elevation, on a cluttered background (``--background``), then written as ``obj<N>__<azimuth>.png`` (COIL-100's
names; class i of the object set is ``obj<i+1>``). Lighting: a lamp fixed in the room while the turntable turns, so
the light on the object changes with the azimuth (a gain ``1 + l cos(azimuth - phi)`` and a left-right brightness
ramp of slope ``l/2 sin(azimuth - phi)``, ``phi`` drawn once per set, the same for every class: no class is told by
its brightness alone), and each image may flicker by a further gain in [1 - f, 1 + f]; every image gets Gaussian
sensor noise (``--noise`` grey levels). ``README.txt`` in the folder says that the set is synthetic, how it was made and which class each object is.
The lighting is applied to the rendered image (the tiny renderer's light is fixed): a photometric change, not a
moving light source; real photographs differ more (shadows, highlights, reflections). Measured here: the plain
eigenspace with noise-copy statistics (the paper's model) does not tolerate an image-to-image flicker of even 3 %
(docs/your-objects.md), so the default flicker is 0.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from avr_sim.views import ModelViewRenderer  # noqa: E402

README = """SYNTHETIC view set (not photographs): rendered by the avr simulator (pybullet tiny renderer) with
tools/make_view_set.py, in the COIL layout (obj<N>__<azimuth>.png, azimuth in degrees, camera elevation {elevation} deg).
object set {object_set_name}; {n_views} views per class, {step} degrees apart; {width}x{height} pixels, vertical field
of view {fov} deg, camera distance {radius} m; background {background}; lighting by azimuth (a fixed lamp, the object turning): gain
1 + {strength:.2f} cos(azimuth - {phi:.0f}), brightness ramp {ramp:.2f} sin(azimuth - {phi:.0f}); per-image flicker gain
+-{flicker:.2f}; sensor noise sigma {noise} grey levels; seed {seed}.
classes: {classes}
"""


def lamp(azimuth: float, strength: float, phi: float) -> tuple[float, float]:
    """The light of a lamp fixed in the room on an object turned to ``azimuth`` (degrees): (gain, ramp slope)."""
    a = np.radians(azimuth - phi)
    return 1.0 + strength * float(np.cos(a)), strength / 2.0 * float(np.sin(a))


def lighting(image: np.ndarray, light: tuple[float, float], flicker: float, noise: float,
             rng: np.random.Generator) -> np.ndarray:
    """``image`` (uint8) under a session's light, a per-image flicker gain and Gaussian sensor noise."""
    img = image.astype(np.float64)
    gain = light[0] * (rng.uniform(1.0 - flicker, 1.0 + flicker) if flicker > 0 else 1.0)
    ramp = light[1] * np.linspace(-1.0, 1.0, img.shape[1])
    img = img * gain * (1.0 + (ramp[None, :, None] if img.ndim == 3 else ramp[None, :]))
    if noise > 0:
        img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def make_view_set(out: Path, object_set: str = "cups", step: float = 5.0, size: int = 32, fov_deg: float = 30.0,
                  radius: float = 0.40, elevation: float = 20.0, background: str = "mild", noise: float = 2.0,
                  strength: float = 0.2, flicker: float = 0.0, seed: int = 0,
                  cache_dir: str | None = None) -> list[str]:
    """Render and write the view set (module doc); returns the class names in the order of obj1, obj2, ..."""
    n = int(round(360.0 / step))
    if n < 2 or abs(n * step - 360.0) > 1e-6:
        raise ValueError(f"--step must divide 360 into at least 2 views, got {step}")
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    phi = float(rng.uniform(0.0, 360.0))
    renderer = ModelViewRenderer(object_set, width=size, height=size, fov_deg=fov_deg, radius=radius,
                                 background=background, fixed_elevation=elevation, cache_dir=cache_dir,
                                 seed=seed, background_seed=seed)
    try:
        names = list(renderer.class_names)
        for i, name in enumerate(names):
            for k in range(n):
                az = k * step
                light = lamp(az, strength, phi)
                image = lighting(renderer.render(name, np.array([az])), light, flicker, noise, rng)
                Image.fromarray(image).save(out / f"obj{i + 1}__{az:g}.png")
    finally:
        renderer.close()
    (out / "README.txt").write_text(README.format(
        elevation=elevation, object_set_name=Path(object_set).name, n_views=n, step=f"{step:g}", width=size,
        height=size, fov=fov_deg, radius=radius, background=background, strength=strength, phi=phi,
        ramp=strength / 2, flicker=flicker, noise=noise, seed=seed, classes=", ".join(f"obj{i + 1} = {c}" for i, c in enumerate(names))))
    return names


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="make_view_set", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--out", required=True, type=Path, help="the folder to write (created)")
    p.add_argument("--object-set", default=str(ROOT / "tests" / "objects" / "data" / "blocks.yaml"),
                   help="the simulator's object set (name or YAML file; default the test blocks)")
    p.add_argument("--step", type=float, default=5.0, help="degrees between views (default 5, as COIL)")
    p.add_argument("--size", type=int, default=32, help="image width and height, pixels (default 32)")
    p.add_argument("--background", default="mild", choices=("uniform", "mild", "heavy"))
    p.add_argument("--noise", type=float, default=2.0, help="sensor noise sigma, grey levels (default 2)")
    p.add_argument("--lighting", type=float, default=0.2, help="lighting change with the azimuth l (default 0.2)")
    p.add_argument("--flicker", type=float, default=0.0, help="per-image lighting change f (default 0)")
    p.add_argument("--elevation", type=float, default=20.0, help="camera elevation, degrees (default 20)")
    p.add_argument("--seed", type=int, default=0)
    ns = p.parse_args(argv)
    names = make_view_set(ns.out, ns.object_set, ns.step, ns.size, elevation=ns.elevation, background=ns.background,
                          noise=ns.noise, strength=ns.lighting, flicker=ns.flicker, seed=ns.seed)
    print(f"wrote a synthetic view set of {len(names)} classes x {int(round(360 / ns.step))} views to {ns.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
