"""The simulation package found by entry point (group ``avr.simulation``, ``avr_nodes.simulation``).

This repository's sim/ registers every part avr_nodes asks for (its objects are the ones avr_sim defines, read
through the entry points), and the ROS package of its executables is the distribution that registers them. A
second package that registers the group is refused in one line naming both; with none installed, or with a part
that cannot be imported, each part's error is one line saying what is missing and what to do.
"""
from __future__ import annotations

import sys
from importlib.metadata import EntryPoint, EntryPoints
from pathlib import Path

import pytest

from avr_nodes import simulation
from avr_nodes.assembly import object_set_class_names
from avr_nodes.nodes.consistency import _package

REPO = Path(__file__).resolve().parents[2]


def test_sim_registers_every_part_and_names_its_package():
    import avr_sim.objects
    import avr_sim.robot_node
    import avr_sim.sim_node
    import avr_sim.simulator
    import avr_sim.views

    assert simulation.model_view_renderer() is avr_sim.views.ModelViewRenderer
    assert simulation.simulator() is avr_sim.simulator.Simulator
    assert simulation.simulator_node() is avr_sim.sim_node.SimulatorNode
    assert simulation.robot_node() is avr_sim.robot_node.RobotNode
    assert simulation.object_set("cups") is avr_sim.objects.object_set("cups")
    assert simulation.simulator_arguments({"width": 32}) == avr_sim.simulator.simulator_arguments({"width": 32})
    assert object_set_class_names("cups") == tuple(avr_sim.objects.object_set("cups").class_names)
    assert simulation.package() == "avr_sim" and _package("simulator") == "avr_sim"
    assert _package("termination") == "avr_nodes"
    assert simulation.modules() == ("avr_sim",)
    registered = {ep.name for ep in simulation.entry_points(group=simulation.ENTRY_POINT_GROUP)}
    assert registered == set(simulation.PARTS)


def test_sim_setup_declares_the_group():
    """The metadata above may come from the venv's editable install or a sourced workspace: sim/setup.py itself
    declares every part (the colcon build and the bootstrap read it)."""
    text = (REPO / "sim" / "setup.py").read_text()
    assert f'"{simulation.ENTRY_POINT_GROUP}": [' in text
    for part in simulation.PARTS:
        assert f"'{part} = avr_sim." in text, part


def _only(eps: list[EntryPoint]):
    return lambda group: EntryPoints(ep for ep in eps if ep.group == group)


def test_no_simulation_package_is_one_line_saying_what_to_do(monkeypatch):
    monkeypatch.setattr(simulation, "entry_points", _only([]))
    with pytest.raises(ImportError) as err:
        object_set_class_names("cups")
    message = str(err.value)
    assert "\n" not in message and isinstance(err.value, simulation.SimulationMissingError)
    assert message.startswith("the object set 'cups' needs a simulation package (entry point 'object_set' in group "
                              "avr.simulation")
    assert "make bootstrap" in message and "source ros2_ws/install/setup.bash" in message
    with pytest.raises(simulation.SimulationMissingError, match="^the 'sim' environment needs a simulation"):
        simulation.simulator()
    assert simulation.package() is None and simulation.modules() == ()
    assert _package("simulator") == "<simulation package>"


def test_a_part_that_cannot_be_imported_is_named_with_its_package(monkeypatch):
    ep = EntryPoint("simulator", "no_such_simulator_module:Simulator", simulation.ENTRY_POINT_GROUP)
    monkeypatch.setattr(simulation, "entry_points", _only([ep]))
    with pytest.raises(simulation.SimulationMissingError) as err:
        simulation.simulator()
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("the 'sim' environment needs the simulation package an unknown package "
                              "(no_such_simulator_module:Simulator), which cannot be imported (ModuleNotFoundError")


def test_two_simulation_packages_are_refused(tmp_path, monkeypatch):
    info = tmp_path / "other_sim-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: other_sim\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[avr.simulation]\nobject_set = other_sim.objects:object_set\n")
    monkeypatch.setattr(sys, "path", [str(tmp_path), *sys.path])
    with pytest.raises(simulation.SimulationMissingError) as err:
        simulation.object_set("cups")
    assert str(err.value) == ("two simulation packages are installed (avr_sim, other_sim: entry point group "
                              "avr.simulation); uninstall one or leave it off the Python path")
