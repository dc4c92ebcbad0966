"""The SDF models: frames, constants shared with the vision blocks, clear errors."""

import re
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from paper_robot import PIONEER
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from mmvs_drake.robot import models, package
from mmvs_drake.robot.models import (
    MARKER_RADIUS_M,
    MARKER_SEPARATION_M,
    OBSTACLE_COLOR_RGBA,
    OBSTACLE_FRICTION,
    add_floor,
    add_mobile_manipulator,
    add_obstacle,
    add_target,
)
from mmvs_drake.robot.package import model_path, model_url, package_map, resolve_url

REPO = Path(__file__).resolve().parents[1]
#: The paper's robot's model and χ files (its description's URLs).
ROBOT = PIONEER
ROBOT_MODEL = ROBOT.description.model.removeprefix(package.PACKAGE_URL_PREFIX)
ROBOT_CHI_FILE = ROBOT.description.plants.reduced.chi.removeprefix(package.PACKAGE_URL_PREFIX)
MODEL_FILES = (ROBOT_MODEL, models.TARGET_MODEL, models.FLOOR_MODEL, ROBOT_CHI_FILE)


def test_every_model_file_exists():
    for name in MODEL_FILES:
        assert model_path(name).is_file()


def test_package_xml_names_the_package():
    root = ElementTree.parse(package.MODELS_DIR / "package.xml").getroot()
    assert root.get("format") == "2"
    assert root.findtext("name") == package.PACKAGE_NAME == "mmvs_drake_models"
    assert package_map().GetPackageNames() == [package.PACKAGE_NAME]


def test_every_package_url_of_the_code_resolves_to_a_file():
    """The URLs built from the model names, and those written in code, scenarios and models."""
    urls = {model_url(name) for name in MODEL_FILES}
    pattern = re.compile(r"package://[\w.-]+/[\w./-]*[\w]")
    for path in [*REPO.glob("mmvs_drake/**/*.py"), *REPO.glob("mmvs_drake/**/*.yaml")]:
        urls.update(pattern.findall(path.read_text(encoding="utf-8")))
    for path in [*package.MODELS_DIR.glob("*.sdf"), *package.MODELS_DIR.glob("*.yaml")]:
        urls.update(pattern.findall(path.read_text(encoding="utf-8")))
    assert "package://mmvs_drake_models/mobile_manipulator_chi.yaml" in urls  # the scenarios'
    resolver = package_map()
    for url in sorted(urls):
        assert url.startswith(package.PACKAGE_URL_PREFIX), url
        path = Path(resolver.ResolveUrl(url))  # Drake's resolution, as the parser does it
        assert path.is_file(), url
        expected = package.MODELS_DIR / url.removeprefix(package.PACKAGE_URL_PREFIX)
        assert path == resolve_url(url) == expected


def test_unresolvable_urls_are_named():
    with pytest.raises(FileNotFoundError, match=r"package://mmvs_drake_models/nope\.sdf"):
        resolve_url("package://mmvs_drake_models/nope.sdf")
    with pytest.raises(ValueError, match=r"package://other/robot\.sdf"):
        resolve_url("package://other/robot.sdf")


def test_models_dir_without_package_xml_is_named(tmp_path, monkeypatch):
    (tmp_path / ROBOT_MODEL).write_text(model_path(ROBOT_MODEL).read_text())
    monkeypatch.setattr(package, "MODELS_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "package.xml")):
        add_mobile_manipulator(MultibodyPlant(0.0), ROBOT)


def test_missing_model_file_is_named(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="no_such_robot.sdf"):
        model_path("no_such_robot.sdf")
    monkeypatch.setattr(package, "MODELS_DIR", tmp_path)
    plant = MultibodyPlant(0.0)
    with pytest.raises(FileNotFoundError, match=str(tmp_path / ROBOT_MODEL)):
        add_mobile_manipulator(plant, ROBOT)


def test_target_markers_match_constants():
    plant = MultibodyPlant(0.0)
    target = add_target(plant)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, target, [1.0, 2.0, 0.4, 0.55])
    p1 = plant.GetBodyByName("marker_1").EvalPoseInWorld(context).translation()
    p2 = plant.GetBodyByName("marker_2").EvalPoseInWorld(context).translation()
    # The mast is at the target's centre and vertical; mast_height is marker_2's height.
    np.testing.assert_allclose(p2, [1.0, 2.0, 0.55], atol=1e-12)
    np.testing.assert_allclose(p1 - p2, [0, 0, MARKER_SEPARATION_M], atol=1e-12)
    assert plant.num_positions(target) == 4


def test_marker_radius_matches_sdf():
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(0.0))
    scene_graph = builder.AddSystem(SceneGraph())
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    add_target(plant)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    for name in models.MARKER_BODIES:
        (geometry,) = plant.GetVisualGeometriesForBody(plant.GetBodyByName(name))
        assert inspector.GetShape(geometry).radius() == pytest.approx(MARKER_RADIUS_M)


def test_robot_positions_are_q():
    plant = MultibodyPlant(0.0)
    robot = add_mobile_manipulator(plant, ROBOT)
    plant.Finalize()
    assert plant.num_positions(robot) == 6
    assert plant.num_velocities(robot) == 6
    names = [plant.get_joint(j).name() for j in plant.GetJointIndices(robot)]
    for name in ("platform_planar", "theta1", "theta2", "theta3"):
        assert name in names
    # The planar joint comes first, so plant positions are [x, y, ψ, θ1, θ2, θ3].
    assert plant.GetJointByName("platform_planar").position_start() == 0
    assert plant.GetJointByName("theta3").position_start() == 5


def test_obstacle_is_a_welded_cylinder_of_the_given_size():
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(0.0))
    scene_graph = builder.AddSystem(SceneGraph())
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    add_floor(plant)
    instance = add_obstacle(plant, (2.0, -1.0), radius=0.25, height=0.4)
    plant.Finalize()
    assert plant.GetModelInstanceName(instance) == "obstacle"
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName("obstacle", instance)
    (geometry,) = plant.GetCollisionGeometriesForBody(body)
    (visual,) = plant.GetVisualGeometriesForBody(body)
    for g in (geometry, visual):
        shape = inspector.GetShape(g)
        assert shape.radius() == pytest.approx(0.25)
        assert shape.length() == pytest.approx(0.4)
        X_BG = inspector.GetPoseInFrame(g)
        np.testing.assert_allclose(X_BG.translation(), [0, 0, 0.2], atol=1e-12)
    assert inspector.GetName(geometry) == "obstacle::obstacle_collision"
    friction = inspector.GetProximityProperties(geometry).GetProperty(
        "material", "coulomb_friction"
    )
    assert (friction.static_friction(), friction.dynamic_friction()) == OBSTACLE_FRICTION
    diffuse = inspector.GetPerceptionProperties(visual).GetProperty("phong", "diffuse")
    np.testing.assert_allclose(diffuse.rgba, OBSTACLE_COLOR_RGBA)
    context = plant.CreateDefaultContext()
    np.testing.assert_allclose(
        body.EvalPoseInWorld(context).translation(), [2.0, -1.0, 0.0], atol=1e-12
    )
    assert plant.num_positions(instance) == 0


@pytest.mark.parametrize("field,kwargs", [("radius", {"radius": 0.0}), ("height", {"height": -1})])
def test_bad_obstacle_size_is_named(field, kwargs):
    plant = MultibodyPlant(0.0)
    args = {"radius": 0.2, "height": 0.3, **kwargs}
    with pytest.raises(ValueError, match=f"obstacle.{field}"):
        add_obstacle(plant, (0, 0), **args)
