"""core.collision on the URDF's collision meshes of the Panda and the iiwa: home is free, the table, the object body,
an obstacle and the camera housing are touched where they should be, the arm folded onto itself is caught, links
joined by a joint are never paired, a straight path is checked along its length."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from avr_nodes.core.collision import CollisionChecker
from avr_nodes.core.planning_scene import Obstacle

#: a configuration folding the arm onto itself (the hand into the upper arm / the wrist onto the base)
FOLDED = {"panda": [0.0, 0.0, 0.0, -3.0, 0.0, 0.5, 0.0], "iiwa": [0.0, 2.0, 0.0, -2.0, 0.0, 0.0, 0.0]}


def _link_pairs(contacts: list[str], links: set[str]) -> list[str]:
    return [c for c in contacts if all(side in links for side in c.split(" - "))]


def test_home_is_free(arm):
    assert arm.checker.contacts(arm.kinematics.home_q) == []
    assert arm.checker.free(arm.kinematics.home_q)
    configured = CollisionChecker(arm.kinematics, arm.config.planning_scene)  # the configuration's own scene
    assert configured.contacts(arm.kinematics.home_q) == []


def test_a_link_through_the_table_is_named_with_the_table(arm):
    k, rng = arm.kinematics, np.random.default_rng(4)
    for _ in range(500):
        q = rng.uniform(k.lower, k.upper)
        if k.camera_pose(q)[0][2] < -0.15:  # the camera (on the last link) 15 cm under the table top
            break
    else:
        pytest.fail("no configuration with the camera under the table in 500 draws")
    hits = arm.checker.contacts(q)
    assert any(c.endswith(" - table") for c in hits), hits
    assert not arm.checker.free(q)
    lowered = arm.checker_with(table_height=-5.0)  # the same configuration over a table far below
    assert not any(c.endswith(" - table") for c in lowered.contacts(q))


def test_the_object_body_and_its_margin(arm):
    q = arm.view_a
    assert not any("object" in c for c in arm.checker.contacts(q))
    # the camera's distance from the object axis: a body wider than that (with the margin) takes it in
    pos, _ = arm.kinematics.camera_pose(q)
    reach = float(np.hypot(pos[0], pos[1]))
    hits = arm.checker_with(object_radius=reach, object_height=1.0, object_margin=0.02).contacts(q)
    assert any(c.endswith(" - object") for c in hits), hits


def test_the_camera_housing_rides_on_the_tool(arm):
    q = arm.view_a
    pos, rot = arm.kinematics.camera_pose(q)
    inside = pos - rot[:, 2] * 0.02  # 2 cm behind the lens, in the housing
    dot = (Obstacle("dot", "sphere", (0.005,), tuple(inside)),)
    assert "camera - dot" in arm.checker_with(obstacles=dot).contacts(q)
    assert "camera - dot" not in arm.checker_with(obstacles=dot, camera_box=(0.0, 0.0, 0.0)).contacts(q)


def test_the_arm_folded_onto_itself_is_caught(arm):
    q = np.clip(np.array(FOLDED[arm.name]), arm.kinematics.lower, arm.kinematics.upper)
    links = set(arm.checker.links)
    hits = _link_pairs(arm.checker.contacts(q), links)
    assert hits, arm.checker.contacts(q)
    no_self = arm.checker_with(self_collision=False)
    assert _link_pairs(no_self.contacts(q), links) == []
    # a configured pair is never checked
    a, b = hits[0].split(" - ")
    assert hits[0] not in arm.checker_with(disabled_pairs=((b, a),)).contacts(q)


def test_links_joined_by_a_joint_are_never_paired(arm):
    """At home the meshes of neighbouring links overlap (checked here on every pair with coal); the checker
    leaves those pairs out and home is free."""
    cfg, k = arm.config, arm.kinematics
    geom = pin.buildGeomFromUrdf(k.full_model, str(cfg.urdf), pin.GeometryType.COLLISION,
                                 package_dirs=[str(cfg.urdf.parent)])
    model = k.full_model
    if k.locked_joint_ids:
        model, geom = pin.buildReducedModel(k.full_model, geom, k.locked_joint_ids, k.reference_q)
    geom.addAllCollisionPairs()
    gdata = pin.GeometryData(geom)
    pin.computeCollisions(model, model.createData(), geom, gdata, k.home_q, False)
    name = [model.frames[g.parentFrame].name for g in geom.geometryObjects]
    touching = {(name[p.first], name[p.second]) for p, r in zip(geom.collisionPairs, gdata.collisionResults)
                if r.isCollision()}
    assert touching, "the neighbouring links' meshes should overlap at home"
    excluded = arm.checker.excluded_pairs
    for a, b in touching:
        assert excluded.get((a, b)) in ("adjacent", "rigid") or excluded.get((b, a)) in ("adjacent", "rigid")
    checked = {frozenset(p) for p in arm.checker.pairs}
    adjacent = [pair for pair, why in excluded.items() if why == "adjacent"]
    assert len(adjacent) >= len(cfg.arm_joints)  # base - link 1 - ... - link 7 at least
    assert not any(frozenset(p) in checked for p in adjacent)
    assert arm.checker.contacts(k.home_q) == []


def test_an_unknown_body_in_disabled_pairs_is_refused(arm):
    with pytest.raises(ValueError, match="planning_scene.disabled_pairs names no_such_link"):
        arm.checker_with(disabled_pairs=(("no_such_link", "table"),))


def test_the_straight_path_is_checked_along_its_length(arm):
    qa, qb = arm.view_a, arm.view_b
    assert arm.checker.path_contacts(qa, qb) == []
    qm = (qa + qb) / 2
    # a small box where the tool passes halfway, clear of both ends
    box = (Obstacle("post", "box", (0.04, 0.04, 0.04), tuple(arm.link_position(qm, arm.config.tool_link))),)
    blocked = arm.checker_with(obstacles=box)
    assert blocked.contacts(qa) == [] and blocked.contacts(qb) == []
    hits = blocked.path_contacts(qa, qb)
    assert hits and all(c.endswith(" - post") for c in hits), hits
    assert blocked.polyline_contacts(np.vstack([qa, qa, qb])) == hits
    with pytest.raises(ValueError, match="finite arm joint angles"):
        blocked.path_contacts(qa, qb[:3])


def test_an_obstacle_named_like_a_link_is_refused(panda):
    with pytest.raises(ValueError, match="panda_link3 is a link of panda.urdf"):
        panda.checker_with(obstacles=(Obstacle("panda_link3", "sphere", (0.1,), (1.0, 1.0, 1.0)),))
