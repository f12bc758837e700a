#!/usr/bin/env bash
# Bootstrap the development environment: .venv with the pinned packages, then the colcon
# workspace in ros2_ws/. Idempotent: each step runs only when its inputs changed.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

# One bootstrap at a time (parallel `make` calls share the venv).
exec 9>"$root/.bootstrap.lock"
flock 9

python=${AVR_PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "bootstrap: creating .venv with $($python --version 2>&1)"
  "$python" -m venv .venv
fi

lock_hash=$(sha256sum requirements/lock.txt | cut -c1-16)
if [ "$(cat .venv/.avr-lock 2>/dev/null || true)" != "$lock_hash" ]; then
  echo "bootstrap: installing requirements/lock.txt into .venv (about a minute)"
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements/lock.txt
  echo "$lock_hash" > .venv/.avr-lock
fi

# The simulation package's metadata in the venv: avr_nodes finds sim/ by its entry points (group avr.simulation,
# avr_nodes/avr_nodes/simulation.py), and the tests and scripts that import from the source folders see no colcon
# egg-info. An editable install (the code stays in sim/, no copy, no data files) gives every .venv/bin/python
# the entry points; rerun when sim/'s setup changes. A sourced workspace's egg-info comes first on PYTHONPATH.
sim_hash=$(cat sim/setup.py sim/setup.cfg | sha256sum | cut -c1-16)
if [ "$(cat .venv/.avr-sim 2>/dev/null || true)" != "$sim_hash" ] \
    || ! compgen -G ".venv/lib/python*/site-packages/avr_sim-*.dist-info" >/dev/null; then
  echo "bootstrap: installing sim/ into .venv (editable: the avr.simulation entry points)"
  if ! out=$(.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
      --no-index -e sim 2>&1); then  # setuptools' deprecation notes shown only when it fails
    echo "$out" >&2
    echo "bootstrap: pip could not install sim/ in editable mode (above)" >&2
    exit 1
  fi
  echo "$sim_hash" > .venv/.avr-sim
fi

# The workspace is built with --symlink-install, so edits to Python modules need no rebuild;
# package metadata, entry points and data files do.
ws_hash=$( { echo "$lock_hash"; \
  find avr_interfaces avr_nodes sim -maxdepth 2 \( -name package.xml -o -name setup.py -o -name setup.cfg \
       -o -path '*/resource/*' -o -path '*/config/*' \) -type f -print0 | sort -z | xargs -0 sha256sum; } \
  | sha256sum | cut -c1-16)
if [ "$(cat ros2_ws/install/.avr-build 2>/dev/null || true)" != "$ws_hash" ] || [ ! -d ros2_ws/install ]; then
  echo "bootstrap: colcon build in ros2_ws"
  (cd ros2_ws && ../.venv/bin/colcon --log-base log build --symlink-install \
      --event-handlers console_direct- summary+ 2>&1 | tail -n 3)
  echo "$ws_hash" > ros2_ws/install/.avr-build
fi
