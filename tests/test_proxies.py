"""Convex proxies of collision geometry: capsules that bound meshes, tight enough to help."""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin
import pytest

from space_teleop.planner import from_urdf, proxies
from space_teleop.planner.proxies import (
    RADIUS_SLACK,
    capsule_distances,
    capsule_volume,
    fit_capsule,
    fit_mesh,
    geometry_proxies,
)
from space_teleop.planner.robots import robot_data_dir

#: Measured on the stock Panda's nine collision meshes: 1.46 (link4) to 2.36 (link0).
MAX_CAPSULE_TO_HULL = 3.0


@pytest.fixture(autouse=True, scope="module")
def _private_cache(tmp_path_factory):
    """Fits go to a cache folder of this module's own (and are made once per module)."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("SPACE_TELEOP_CACHE", str(tmp_path_factory.mktemp("cache")))
        proxies._FITS.clear()
        yield
    proxies._FITS.clear()


@pytest.fixture(scope="module")
def panda():
    """The stock Panda URDF from example-robot-data (fails if the package is missing)."""
    return from_urdf(robot_data_dir() / "panda_description/urdf/panda.urdf", "panda_hand_tcp")


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    return pin.exp3(rng.normal(size=3))


def _capsule_surface(rng, center, R, radius, half_length, n=800) -> np.ndarray:
    """Points on a capsule's surface (cylinder side and both caps)."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    z = rng.uniform(-half_length, half_length, size=n)
    side = np.column_stack((u[:, 0], u[:, 1], np.zeros(n)))
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    pts = np.where(
        (rng.uniform(size=n) < 0.5)[:, None],
        side * radius + np.column_stack((np.zeros(n), np.zeros(n), z)),
        u * radius + np.column_stack((np.zeros(n), np.zeros(n), np.sign(u[:, 2]) * half_length)),
    )
    return center + pts @ R.T


def test_a_capsule_is_recovered():
    rng = np.random.default_rng(0)
    R0, c0 = _random_rotation(rng), rng.normal(size=3)
    points = _capsule_surface(rng, c0, R0, 0.1, 0.3)
    center, R, radius, half_length = fit_capsule(points)
    assert radius == pytest.approx(0.1, rel=0.02)
    assert half_length == pytest.approx(0.3, rel=0.02)
    assert abs(R[:, 2] @ R0[:, 2]) > 1 - 1e-4
    np.testing.assert_allclose(center, c0, atol=5e-3)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize("seed", range(6))
def test_every_vertex_is_inside_random_clouds(seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(rng.integers(5, 300), 3)) * rng.uniform(0.01, 2.0, size=3)
    points = points @ _random_rotation(rng).T + rng.normal(size=3)
    center, R, radius, half_length = fit_capsule(points)
    assert capsule_distances(points, center, R, half_length).max() <= radius
    assert half_length >= 0.0 and radius > 0.0


def test_degenerate_inputs():
    point = np.array([[1.0, 2.0, 3.0]])
    center, _, radius, half_length = fit_capsule(np.repeat(point, 4, axis=0))
    np.testing.assert_allclose(center, point[0])
    assert radius == RADIUS_SLACK and half_length == 0.0
    # two points: the segment between them, no radius to speak of
    center, R, radius, half_length = fit_capsule(np.array([[0, 0, 0], [0, 0, 2.0]]))
    assert half_length == pytest.approx(1.0) and radius < 1e-6
    # a flat square (coplanar: no 3-D hull) is still bounded
    square = np.array([[x, y, 0.0] for x in (0, 1) for y in (0, 1)] * 3) + 1e-3 * np.arange(12)[
        :, None
    ] * np.array([1, 0, 0])
    center, R, radius, half_length = fit_capsule(square)
    assert capsule_distances(square, center, R, half_length).max() <= radius
    for bad in (np.zeros((0, 3)), np.zeros((3, 2)), np.array([[0, 0, np.nan]])):
        with pytest.raises(ValueError):
            fit_capsule(bad)


def test_panda_meshes_are_bounded_and_not_wasted(panda):
    """Every vertex of every stock Panda mesh inside its capsule; capsule ≤ 3× the hull.

    The sphere around the mesh's AABB (what the compiled broad phase uses for meshes
    today) is reported alongside: the capsule is 1.5–4.0× smaller than it.
    """
    ratios = {}
    meshes = 0
    for obj in panda.collision_model.geometryObjects:
        if not isinstance(obj.geometry, coal.BVHModelBase):
            continue
        meshes += 1
        vertices = np.array(obj.geometry.vertices())
        fit = fit_mesh(vertices)
        reach = capsule_distances(vertices, fit.center, fit.R, fit.half_length).max()
        assert reach <= fit.radius, obj.name
        assert fit.hull.is_convex and fit.hull.volume > 0
        ratio = fit.capsule_volume / fit.hull.volume
        obj.geometry.computeLocalAABB()
        sphere = 4 / 3 * math.pi * obj.geometry.aabb_radius**3
        ratios[obj.name] = (round(float(ratio), 2), round(float(sphere / fit.capsule_volume), 1))
        assert ratio <= MAX_CAPSULE_TO_HULL, (obj.name, ratio)
        assert fit.capsule_volume < sphere, obj.name
    assert meshes == 9, ratios
    print("capsule / hull, AABB sphere / capsule:", ratios)


def test_fits_are_cached_on_disk_and_checked_when_read(panda, tmp_path, monkeypatch):
    monkeypatch.setenv("SPACE_TELEOP_CACHE", str(tmp_path))
    vertices = np.array(panda.collision_model.geometryObjects[3].geometry.vertices())
    proxies._FITS.clear()
    first = fit_mesh(vertices)
    (path,) = (tmp_path / "proxies").glob("capsule-*.json")
    proxies._FITS.clear()
    again = fit_mesh(vertices)
    assert again.radius == first.radius and again is not first
    # a cache entry that would not bound the mesh is ignored (and fitted again)
    path.write_text(path.read_text().replace(repr(first.radius), "0.001"))
    proxies._FITS.clear()
    assert fit_mesh(vertices).radius == pytest.approx(first.radius)
    path.write_text("not json")
    proxies._FITS.clear()
    assert fit_mesh(vertices).radius == pytest.approx(first.radius)


def test_geometry_proxies_of_the_panda(panda):
    items = geometry_proxies(panda.collision_model)
    objects = panda.collision_model.geometryObjects
    assert len(items) == len(objects)
    cached = panda.collision_proxies
    assert cached is panda.collision_proxies  # fitted once per model
    assert [(p.kind, p.size.tolist()) for p in cached] == [(p.kind, p.size.tolist()) for p in items]
    for proxy, obj in zip(items, objects, strict=True):
        assert proxy.parent_joint == obj.parentJoint and proxy.name == obj.name
        if isinstance(obj.geometry, coal.Box):
            assert proxy.kind == "box" and proxy.exact
            np.testing.assert_allclose(proxy.size, obj.geometry.halfSide)
            continue
        assert proxy.kind == "capsule" and not proxy.exact
        # the capsule in the joint frame bounds the mesh placed in the joint frame
        vertices = np.array(obj.geometry.vertices())
        in_joint = vertices @ obj.placement.rotation.T + obj.placement.translation
        reach = capsule_distances(
            in_joint, proxy.placement.translation, proxy.placement.rotation, proxy.size[1]
        ).max()
        assert reach <= proxy.size[0]
        expected = obj.placement * proxy.offset
        np.testing.assert_allclose(proxy.placement.homogeneous, expected.homogeneous)


def test_capsule_distance_is_a_lower_bound_of_the_exact_distance(panda):
    """What the broad phase relies on: proxy distance ≤ coal's mesh distance."""
    rng = np.random.default_rng(3)
    items = geometry_proxies(panda.collision_model)
    sphere = coal.Sphere(0.05)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    checked = 0
    for proxy, obj in zip(items, panda.collision_model.geometryObjects, strict=True):
        if proxy.kind != "capsule":
            continue
        for _ in range(20):
            centre = rng.normal(size=3) * 0.15
            result.clear()
            exact = coal.distance(
                obj.geometry, coal.Transform3s(), sphere, coal.Transform3s(np.eye(3), centre),
                request, result,
            )  # fmt: skip
            axial = capsule_distances(
                centre[None], proxy.offset.translation, proxy.offset.rotation, proxy.size[1]
            )[0]
            bound = axial - proxy.size[0] - sphere.radius
            assert bound <= exact + 1e-9, (obj.name, bound, exact)
            checked += 1
    assert checked == 9 * 20


def test_primitives_map_to_themselves_or_their_capsule():
    model = pin.GeometryModel()
    shapes = [coal.Sphere(0.2), coal.Box(0.2, 0.4, 0.6), coal.Capsule(0.1, 0.5)]
    shapes.append(coal.Cylinder(0.1, 0.5))
    placement = pin.SE3(pin.exp3(np.array([0.1, 0.2, 0.3])), np.array([1.0, 2.0, 3.0]))
    for i, shape in enumerate(shapes):
        model.addGeometryObject(pin.GeometryObject(f"g{i}", 0, placement, shape))
    kinds = [(p.kind, p.exact, p.size.round(3).tolist()) for p in geometry_proxies(model)]
    assert kinds == [
        ("sphere", True, [0.2, 0.0, 0.0]),
        ("box", True, [0.1, 0.2, 0.3]),
        ("capsule", True, [0.1, 0.25, 0.0]),
        ("capsule", False, [0.1, 0.25, 0.0]),
    ]
    assert capsule_volume(1.0, 0.0) == pytest.approx(4 / 3 * math.pi)
