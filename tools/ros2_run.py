#!/usr/bin/env python3
"""`ros2 run` for machines without the ros2 CLI.

Usage: ros2_run.py [--install DIR] PACKAGE EXECUTABLE [ARGS...]

Applies the environment hooks of a colcon install space (what `source install/setup.bash`
does: it reads each package's ``share/<pkg>/package.dsv``), asks the ament index
(``ament_index_python``) for the package prefix, and execs ``<prefix>/lib/<pkg>/<exe>``: the
same file that ``ros2 run`` would exec on a real ROS 2 install.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

DEFAULT_INSTALL = Path(__file__).resolve().parent.parent / "ros2_ws" / "install"


def _apply_dsv(prefix: Path, dsv: Path, env: dict[str, str], seen: set[Path]) -> None:
    """Apply one colcon .dsv hook file (and the files it sources) to ``env``."""
    dsv = dsv.resolve()
    if dsv in seen or not dsv.is_file():
        return
    seen.add(dsv)
    for line in dsv.read_text().splitlines():
        kind, _, rest = line.partition(";")
        if kind == "source":
            target = (prefix / rest) if not os.path.isabs(rest) else Path(rest)
            if target.suffix == ".dsv":
                _apply_dsv(prefix, target, env, seen)
        elif kind in ("prepend-non-duplicate", "append-non-duplicate", "set", "set-if-unset"):
            var, _, value = rest.partition(";")
            values = [str(prefix / v) if v and not os.path.isabs(v) else (v or str(prefix))
                      for v in value.split(";")]
            if kind == "set" or (kind == "set-if-unset" and var not in env):
                env[var] = values[0]
                continue
            if kind == "set-if-unset":
                continue
            current = [p for p in env.get(var, "").split(os.pathsep) if p]
            new = [v for v in values if v not in current]
            env[var] = os.pathsep.join(new + current if kind.startswith("prepend") else current + new)


def workspace_env(install: Path = DEFAULT_INSTALL, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment that sourcing ``install/setup.bash`` would give."""
    install = Path(install)
    if not (install / "setup.bash").is_file():
        raise FileNotFoundError(
            f"{install} is not a colcon install space (no setup.bash): run `make bootstrap` first")
    env = dict(os.environ if base is None else base)
    seen: set[Path] = set()
    for pkg_dir in sorted(p for p in install.iterdir() if p.is_dir()):
        dsv = pkg_dir / "share" / pkg_dir.name / "package.dsv"
        if dsv.is_file():
            _apply_dsv(pkg_dir, dsv, env, seen)
    return env


def find_executable(package: str, executable: str, env: dict[str, str]) -> Path:
    """Resolve (package, executable) through the ament index, as `ros2 run` does."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    saved = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = env.get("AMENT_PREFIX_PATH", "")
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise SystemExit(f"ros2_run: package '{package}' not found in the ament index "
                         f"(AMENT_PREFIX_PATH={env.get('AMENT_PREFIX_PATH', '')})") from None
    finally:
        if saved is None:
            os.environ.pop("AMENT_PREFIX_PATH", None)
        else:
            os.environ["AMENT_PREFIX_PATH"] = saved
    path = prefix / "lib" / package / executable
    if not os.access(path, os.X_OK):
        available = sorted(p.name for p in (prefix / "lib" / package).glob("*")) if (prefix / "lib" / package).is_dir() else []
        raise SystemExit(f"ros2_run: no executable '{executable}' in package '{package}' "
                         f"(available: {', '.join(available) or 'none'})")
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--install", type=Path, default=DEFAULT_INSTALL, help="colcon install space")
    parser.add_argument("package")
    parser.add_argument("executable")
    parser.add_argument("args", nargs=argparse.REMAINDER)
    ns = parser.parse_args(argv)
    env = workspace_env(ns.install)
    # Never multicast off this machine unless the user asked for another range.
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    path = find_executable(ns.package, ns.executable, env)
    sys.stdout.flush()
    os.execve(str(path), [str(path), *ns.args], env)


if __name__ == "__main__":
    main()
