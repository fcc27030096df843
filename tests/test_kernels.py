"""Compiled kernels against their references: LAPACK, pinocchio, coal, and the same law
run interpreted (numba's JIT off: numpy/LAPACK linear algebra, pinocchio kinematics,
coal distances)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import SmoothMotion, random_q
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from space_teleop.planner.kernels import distance as kdist
from space_teleop.planner.kernels import frames, linalg
from space_teleop.planner.planner import SOLVER_NAMES, Planner
from space_teleop.planner.simulator import Simulator

finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)
NO_POINTS = np.zeros((0, 3))  # a primitive's hull points (none)


# --- linear algebra ---------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 6).flatmap(
        lambda m: st.integers(m, 12).flatmap(lambda n: arrays(float, (m, n), elements=finite))
    )
)
def test_svd_matches_lapack(A):
    """Singular values to 1e-12·σ_max; U Σ Vᵗ rebuilds A to 1e-12·σ_max; U, V orthonormal.

    One-sided Jacobi is backward stable (error O(ε‖A‖) with a small constant).
    """
    U, sigma, Vt = linalg.svd_thin(A)
    ref = np.linalg.svd(A, compute_uv=False)
    scale = max(float(ref[0]), 1e-300)
    assert np.all(np.diff(sigma) <= 1e-12 * scale)
    np.testing.assert_allclose(sigma, ref, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(U @ np.diag(sigma) @ Vt, A, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(U.T @ U, np.eye(A.shape[0]), atol=1e-12)
    keep = sigma > 1e-10 * scale  # rows of Vᵗ are defined for non-zero σ only
    np.testing.assert_allclose(Vt[keep] @ Vt[keep].T, np.eye(int(keep.sum())), atol=1e-9)


def test_svd_of_rank_deficient_and_zero_matrices():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 2)) @ rng.normal(size=(2, 7))  # rank 2
    sigma = linalg.svd_thin(A)[1]
    assert sigma[2] < 1e-14 * sigma[0]
    U, sigma, Vt = linalg.svd_thin(np.zeros((3, 5)))
    assert np.all(sigma == 0.0) and np.all(Vt == 0.0)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.integers(0, 2**32 - 1))
def test_lu_and_cholesky_solve(n, seed):
    """Relative residuals below 1e-12 for well-conditioned systems (κ ≤ 1e3 here)."""
    rng = np.random.default_rng(seed)
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    A = Q @ np.diag(rng.uniform(1e-3, 1.0, n)) @ np.linalg.qr(rng.normal(size=(n, n)))[0]
    B = rng.normal(size=(n, 3))
    X, ok = linalg.lu_solve(A, B)
    assert ok
    np.testing.assert_allclose(X, np.linalg.solve(A, B), rtol=0, atol=1e-9 * np.abs(X).max())
    H = A @ A.T + 1e-3 * np.eye(n)
    g = rng.normal(size=n)
    x, ok = linalg.cholesky_solve(H, g)
    assert ok
    np.testing.assert_allclose(x, np.linalg.solve(H, g), rtol=0, atol=1e-9 * np.abs(x).max())


def test_singular_systems_are_reported():
    assert not linalg.lu_solve(np.zeros((3, 3)), np.ones((3, 1)))[1]
    assert not linalg.cholesky_solve(-np.eye(3), np.ones(3))[1]
    assert not linalg.cholesky_solve(np.full((2, 2), np.nan), np.ones(2))[1]


# --- geometry ---------------------------------------------------------------------
def test_forward_kinematics_matches_pinocchio(robot):
    """Every joint pose, the joint twists and the centroidal map the step measures, against
    pinocchio's oMi, data.J and computeCentroidalMap: 1e-12 (relative for A_G)."""
    planner = Planner(robot)
    rng = np.random.default_rng(1)
    data = robot.model.createData()
    a = planner.arrays
    for _ in range(10):
        q = random_q(robot, rng)
        targets = planner.default_targets(q)
        planner.measure(q, targets)
        pin.computeJointJacobians(robot.model, data, q)
        A_ref = pin.computeCentroidalMap(robot.model, data, q)
        for j in range(1, robot.model.njoints):
            np.testing.assert_allclose(a["R_w"][j], data.oMi[j].rotation, atol=1e-12)
            np.testing.assert_allclose(a["p_w"][j], data.oMi[j].translation, atol=1e-12)
        np.testing.assert_allclose(a["theta_joint"][2:], robot.theta(q), atol=1e-12)
        np.testing.assert_allclose(a["S"], data.J, atol=1e-12)
        np.testing.assert_allclose(a["A_G"], A_ref, atol=1e-12 * np.abs(A_ref).max())


def test_support_table_matches_pinocchio_jacobians(robot):
    """Columns outside a joint's support are exactly zero in its pinocchio Jacobian."""
    support = Planner(robot).table_arrays["support"]
    q = random_q(robot, np.random.default_rng(2))
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    for j in range(1, robot.model.njoints):
        J = pin.getJointJacobian(robot.model, data, j, pin.WORLD)
        moving = np.abs(J).max(axis=0) > 0.0
        assert np.array_equal(moving, support[j] & moving)
        assert moving[support[j]].all()


def _rotation(rng: np.random.Generator, angle: float | None = None) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(0.0, np.pi) if angle is None else angle
    return pin.exp3(a * axis)


@pytest.mark.parametrize("angle", [None, 0.0, 1e-9, 1e-5, 1e-3, np.pi - 1e-4, np.pi - 1e-8, np.pi])
def test_log3_matches_pinocchio(angle):
    """To 1e-9 rad (pin.log3's own accuracy near π is about 1e-8: compare rotations there)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        R = _rotation(rng, angle)
        w = frames.log3(R)
        assert np.linalg.norm(w) <= np.pi + 1e-12
        np.testing.assert_allclose(pin.exp3(w), R, atol=1e-9)
        if angle is None or angle < 3.0:
            np.testing.assert_allclose(w, pin.log3(R), atol=1e-9)


def _coal_pair(shape, R: np.ndarray, p: np.ndarray, center: np.ndarray, radius: float):
    import coal

    request = coal.DistanceRequest()
    request.gjk_tolerance = 1e-10
    request.enable_signed_distance = True
    result = coal.DistanceResult()
    d = coal.distance(
        shape,
        coal.Transform3s(R, p),
        coal.Sphere(radius),
        coal.Transform3s(np.eye(3), center),
        request,
        result,
    )
    return d, result


@pytest.mark.parametrize("kind", ["sphere", "box", "cylinder", "capsule"])
def test_sphere_distance_matches_coal(kind):
    """Distance, witness points and normal vs coal (GJK/EPA tolerance 1e-10), incl. overlap.

    Separated: 1e-8 m. Overlapping with the sphere's centre outside the shape: the same
    formula, 1e-8 m. Centre inside: both report minus the penetration depth (EPA's
    tolerance here is looser, 1e-6 m).
    """
    import coal

    rng = np.random.default_rng(4)
    sizes = {
        "sphere": (0.3, 0, 0),
        "box": (0.3, 0.2, 0.5),
        "cylinder": (0.1, 0.3, 0),
        "capsule": (0.1, 0.3, 0),
    }
    size = np.array(sizes[kind], dtype=float)
    shape = {
        "sphere": lambda: coal.Sphere(size[0]),
        "box": lambda: coal.Box(*(2 * size)),
        "cylinder": lambda: coal.Cylinder(size[0], 2 * size[1]),
        "capsule": lambda: coal.Capsule(size[0], 2 * size[1]),
    }[kind]()
    code = {"sphere": 0, "box": 1, "cylinder": 2, "capsule": 3}[kind]
    checked = 0
    for _ in range(300):
        R, p = _rotation(rng), rng.normal(scale=0.2, size=3)
        center = p + rng.normal(scale=0.5, size=3)
        radius = rng.uniform(0.02, 0.3)
        out = np.zeros(9)
        d = kdist.sphere_distance(center, radius, p, R, code, size, out)
        d_ref, res = _coal_pair(shape, R, p, center, radius)
        tol = 1e-8 if d > -radius else 1e-6
        assert d == pytest.approx(d_ref, abs=tol)
        if d > 1e-6:  # witnesses and normal are unique when separated
            np.testing.assert_allclose(out[0:3], res.getNearestPoint1(), atol=1e-7)
            np.testing.assert_allclose(out[3:6], res.getNearestPoint2(), atol=1e-7)
            np.testing.assert_allclose(out[6:9], res.normal, atol=1e-7)
            checked += 1
    assert checked > 50


def _check_broad_phase(robot, configurations: int = 40) -> tuple[int, int]:
    """Seeded random configurations and obstacles: every pair the exact distance puts
    inside the buffer is computed exactly (or flagged for coal), and every bound is
    below coal's distance (clipped at 0: penetration depths are not bounded).
    Returns ``(pairs computed exactly in the buffer, pairs flagged)``."""
    from space_teleop.planner.step import measure

    planner = Planner(robot)
    s = planner.settings
    rng = np.random.default_rng(5)
    threshold = s.clearance_min + s.clearance_buffer + 1e-9
    data = robot.model.createData()
    a = planner.arrays
    flagged = exact = 0
    for _ in range(configurations):
        q = random_q(robot, rng)
        q[:3] = 0.0
        targets = planner.default_targets(q)
        targets.obstacle_center = rng.normal(scale=0.8, size=3)
        targets.obstacle_radius = float(rng.uniform(0.05, 0.4))
        center = np.ascontiguousarray(targets.obstacle_center)
        radius = targets.obstacle_radius
        measure(planner.tables, planner.work, q, center, radius, threshold, True)
        dist, needs_exact = a["distance"].copy(), a["needs_exact"].copy()
        reference, witness = dist.copy(), np.zeros((dist.size, 9))
        pin.forwardKinematics(robot.model, data, q)
        planner.pairs.exact(data, center, radius, reference, witness)
        assert np.all(dist <= np.maximum(reference, 0.0) + 1e-9)
        in_buffer = reference < threshold
        computed = np.isclose(dist, reference, atol=1e-8)
        assert np.all(computed[in_buffer] | needs_exact[in_buffer])
        flagged += int(needs_exact.sum())
        exact += int((computed & in_buffer & ~needs_exact).sum())
    return exact, flagged


def test_broad_phase_never_misses_a_pair(robot):
    exact, _ = _check_broad_phase(robot)
    assert exact > 0  # the sphere pairs are exercised


def test_capsule_proxies_bound_the_panda_meshes(panda_on_bus):
    """The stock Panda's meshes behind their fitted capsules (mesh–box, mesh–sphere and
    mesh–mesh pairs, the last through the capsule–capsule bound): no pair in the buffer
    is missed, every bound is below coal's distance, far pairs skip the exact query and
    pairs in the buffer get it compiled (GJK on the meshes' hulls): coal only for
    touching or overlapping shapes (random configurations make some)."""
    from space_teleop.planner.kernels.distance import PROXY_BOX, PROXY_CAPSULE, PROXY_SPHERE

    tables = Planner(panda_on_bus).table_arrays
    kinds = set(tables["b_kind"].tolist())
    assert {PROXY_BOX, PROXY_CAPSULE, PROXY_SPHERE} <= kinds
    exact, flagged = _check_broad_phase(panda_on_bus, configurations=25)
    pairs = tables["proxy_a"].size
    assert exact > 20  # mesh pairs in their buffer: the hulls' GJK, compiled
    assert flagged < 0.1 * 25 * pairs  # coal only for touching shapes


def test_segment_distance_matches_coal_capsules():
    """The capsule–capsule bound's segment distance vs coal's capsule pairs (radius r on
    both: coal's distance + 2r), random, parallel, crossing and degenerate segments."""
    import coal

    rng = np.random.default_rng(8)
    r = 1e-3
    for i in range(400):
        Ra, Rb = _rotation(rng), _rotation(rng)
        if i % 4 == 1:
            Rb = Ra.copy()  # parallel
        a, b = rng.normal(scale=0.3, size=3), rng.normal(scale=0.3, size=3)
        ha, hb = rng.uniform(0.0, 0.4, size=2)
        if i % 8 == 3:
            ha = 0.0  # a point
        d = kdist.segment_segment(a, Ra, ha, b, Rb, hb)
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        req.gjk_tolerance = 1e-12
        coal.distance(
            coal.Capsule(r, 2 * ha), coal.Transform3s(Ra, a),
            coal.Capsule(r, 2 * hb), coal.Transform3s(Rb, b), req, res,
        )  # fmt: skip
        if res.min_distance > 1e-6:  # separated: coal's distance is the segments' − 2r
            assert d == pytest.approx(res.min_distance + 2 * r, abs=1e-9)
        else:
            assert d <= 2 * r + 1e-9


def _random_shape(rng: np.random.Generator):
    import coal

    kind = int(rng.integers(0, 4))
    size = rng.uniform(0.05, 0.5, 3)
    if kind == 0:
        return kind, size, coal.Sphere(size[0])
    if kind == 1:
        return kind, size, coal.Box(*(2 * size))
    if kind == 2:
        return kind, size, coal.Cylinder(size[0], 2 * size[1])
    return kind, size, coal.Capsule(size[0], 2 * size[1])


def _gjk_against_coal(A, B, pose_A, pose_B, request, guess, normal: bool = True):
    """The compiled GJK of shapes ``A``, ``B`` (kind, size, coal geometry, hull points) at
    poses ``(R, c)`` against coal: the distance (None when GJK refused the pair: then
    coal must find them touching or overlapping), asserted to 5e-10 m, the witnesses
    (and the normal) to 1e-4."""
    import coal

    from space_teleop.planner.kernels.gjk import gjk_distance

    (ka, sa, ga, pa), (kb, sb, gb, pb), (RA, cA), (RB, cB) = A, B, pose_A, pose_B
    out = np.zeros(9)
    ok, d = gjk_distance(ka, sa, cA, RA, pa, kb, sb, cB, RB, pb, 1e-10, out, guess)
    result = coal.DistanceResult()
    d_ref = coal.distance(
        ga, coal.Transform3s(RA, cA), gb, coal.Transform3s(RB, cB), request, result
    )
    if not ok:
        assert d_ref < 1e-6  # only touching or overlapping pairs are refused
        return None
    assert d == pytest.approx(d_ref, abs=5e-10)
    np.testing.assert_allclose(out[0:3], result.getNearestPoint1(), atol=1e-4)
    np.testing.assert_allclose(out[3:6], result.getNearestPoint2(), atol=1e-4)
    if normal:
        np.testing.assert_allclose(out[6:9], result.normal, atol=1e-4)
    return d


def test_gjk_matches_coal():
    """3 000 seeded random pairs of spheres, boxes, cylinders and capsules.

    Separated pairs: the distance to 5e-10 m (both stop at a 1e-10 duality gap), the
    witness points to 1e-4 m (on curved surfaces a gap ε moves them by ~√(2rε)), the
    normal to 1e-4. Overlapping pairs are refused (coal's EPA takes them). A warm start
    gives the same distance.
    """
    import coal

    from space_teleop.planner.kernels.gjk import gjk_distance

    rng = np.random.default_rng(9)
    request = coal.DistanceRequest()
    request.gjk_tolerance = 1e-10
    separated = refused = 0
    for _ in range(3000):
        (ka, sa, ga), (kb, sb, gb) = _random_shape(rng), _random_shape(rng)
        RA, RB = _rotation(rng), _rotation(rng)
        cA = rng.normal(scale=0.2, size=3)
        cB = cA + rng.normal(scale=0.8, size=3)
        guess = np.zeros(3)
        d = _gjk_against_coal(
            (ka, sa, ga, NO_POINTS), (kb, sb, gb, NO_POINTS), (RA, cA), (RB, cB), request, guess
        )
        if d is None:
            refused += 1
            continue
        separated += 1
        ok2, d2 = gjk_distance(
            ka, sa, cA, RA, NO_POINTS, kb, sb, cB, RB, NO_POINTS, 1e-10, np.zeros(9), guess
        )
        assert ok2 and d2 == pytest.approx(d, abs=2e-10)
    assert separated > 1500 and refused > 50


def test_gjk_on_mesh_hulls_matches_coal(panda_on_bus):
    """The Panda's link hulls (coal's qhull of each collision mesh) against each other
    and against random primitives, 1 500 seeded poses: separated pairs to 5e-10 m and
    witnesses to 1e-4 m as above, touching ones refused; the hull of a convex mesh is
    the mesh (example-robot-data's collision meshes are convex: every vertex is on it)."""
    import coal

    from space_teleop.planner.constraints.clearance import convex_hull
    from space_teleop.planner.kernels.gjk import SHAPE_HULL

    meshes = [
        o.geometry for o in panda_on_bus.collision_model.geometryObjects
        if isinstance(o.geometry, coal.BVHModelBase)
    ]  # fmt: skip
    hulls = [convex_hull(m) for m in meshes]
    assert all(h.num_points == m.num_vertices for h, m in zip(hulls, meshes, strict=True))
    points = [np.array(h.points(), dtype=float) for h in hulls]
    rng = np.random.default_rng(11)
    request = coal.DistanceRequest()
    request.gjk_tolerance = 1e-10
    separated = refused = 0
    for _ in range(1500):
        i = int(rng.integers(len(hulls)))
        if rng.random() < 0.5:
            j = int(rng.integers(len(hulls)))
            kb, sb, gb, pb = SHAPE_HULL, np.zeros(3), hulls[j], points[j]
        else:
            (kb, sb, gb), pb = _random_shape(rng), NO_POINTS
        RA, RB = _rotation(rng), _rotation(rng)
        cA = rng.normal(scale=0.1, size=3)
        cB = cA + rng.normal(scale=0.25, size=3)
        hull = (SHAPE_HULL, np.zeros(3), hulls[i], points[i])
        d = _gjk_against_coal(
            hull, (kb, sb, gb, pb), (RA, cA), (RB, cB), request, np.zeros(3), normal=False
        )
        if d is None:
            refused += 1
        else:
            separated += 1
    assert separated > 700 and refused > 50


def test_gjk_and_coal_give_the_same_commands(space_robot):
    """The compiled step with GJK vs with coal for non-sphere pairs, along 3 s of the
    clearance-wander scenario (arm–body rows active): the same active rows, θ̇ within
    1e-4 rad/s (0.025 % of the smallest speed limit; measured 4.6e-5 over 6 s). The
    difference is coal's: its witness points on curved surfaces are off by ~1e-5 m at
    its 1e-10 gap (tightening GJK's own tolerance to 1e-12 does not reduce it)."""
    from space_teleop.app.scenarios import TargetProgram, initial_theta, load_scenario

    robot = space_robot
    scenario = load_scenario("clearance-wander")
    settings = scenario.planner_settings("hybrid")
    with_gjk = Planner(robot, settings)
    with_coal = Planner(robot, scenario.planner_settings("hybrid"), use_gjk=False)
    q = robot.configuration(initial_theta(scenario, robot))
    program, start = TargetProgram(scenario, robot), with_coal.default_targets(q)
    sim = Simulator(robot)
    active = 0
    for k in range(3000):
        targets = program(k * 1e-3, start)
        a = with_gjk.step(q, targets, 1e-3)
        b = with_coal.step(q, targets, 1e-3)
        np.testing.assert_allclose(a.dtheta, b.dtheta, rtol=0, atol=1e-4)
        assert a.active_constraints == b.active_constraints
        active += sum(1 for n in b.active_constraints if "clearance" in n and "obstacle" not in n)
        q = sim.step(q, b.dtheta, 1e-3)
    assert active > 1000  # arm–body clearance rows were exercised


# --- the whole step ---------------------------------------------------------------
SETTING_CASES = {
    "default": {},
    "orientation": {"ee_orientation_weight": 0.3},
    "no-attitude": {"attitude_enabled": False},
    "no-ee": {"ee_enabled": False},
    "no-constraints": {
        "joint_limits_enabled": False,
        "velocity_limits_enabled": False,
        "clearance_enabled": False,
    },
    "no-hard-stage": {"hard_stage": False},
    "no-penalty": {"reaction_penalty": 0.0},
}
INTERPRETED_EVERY = 10  # of the 800 closed-loop states, every 10th is re-run interpreted


def _closed_loop(robot, solver: str, case: str):
    """800 compiled steps at 1 kHz toward a far target with a joint range narrowed past its
    angle and the obstacle at the end effector (joint, speed and clearance rows switch on,
    the hard stage engages). Returns the planner, targets, and the sampled states with
    their compiled results."""
    planner = Planner(robot)
    planner.set_solver(solver)
    for name, value in SETTING_CASES[case].items():
        setattr(planner.settings, name, value)
    q = robot.q_home()
    theta = robot.theta(q)
    bounded = [i for i, j in enumerate(robot.joints) if j.bounded]
    i = bounded[len(bounded) // 2]
    planner.set_joint_range(i, min(theta[i] + 0.05, robot.upper[i]), robot.upper[i])
    targets = planner.default_targets(q)
    targets.obstacle_center = targets.p_world_ee + np.array([0.0, 0.0, 0.3])
    targets.obstacle_radius = 0.2
    targets.p_world_ee = targets.p_world_ee + np.array([0.4, -0.3, 0.2])
    targets.R_world_base = pin.exp3(np.array([0.0, 0.0, 0.05]))
    sim = Simulator(robot)
    samples = []
    for k in range(800):
        prev = planner.dtheta_prev.copy()  # the acceleration limit's reference
        result = planner.step(q, targets, 1e-3)
        if k % INTERPRETED_EVERY == 0:
            samples.append((q.copy(), prev, result))
        q = sim.step(q, result.dtheta, 1e-3)
    return planner, targets, samples


_INTERPRETED_SCRIPT = """
import pickle, sys
import numpy as np
from space_teleop.planner.kernels import INTERPRETED
assert INTERPRETED
from space_teleop.planner.planner import Planner
jobs = pickle.load(sys.stdin.buffer)
out = []
for robot_key, settings, lower, upper, targets, states in jobs:
    from conftest import default_robot, load_six_dof
    robot = default_robot() if robot_key == "space_robot" else load_six_dof()
    planner = Planner(robot, settings)
    planner.lower[:] = lower
    planner.upper[:] = upper
    rows = []
    for q, prev in states:
        planner.dtheta_prev[:] = prev
        r = planner.step(q, targets, 1e-3)
        rows.append((r.dtheta, r.omega_base_world, r.attitude_error, r.ee_position_error,
                     r.constraints.names, r.constraints.activation, r.constraints.margin,
                     r.hard_stage_engaged, r.ee_out_of_reach, r.attitude_residual))
    out.append(rows)
pickle.dump(out, sys.stdout.buffer)
"""


@pytest.fixture(scope="module")
def interpreted_runs(request):
    """Every (robot, solver, case) closed loop run compiled here, its sampled states re-run
    in ONE child process with NUMBA_DISABLE_JIT=1 (the same law, interpreted)."""
    import os
    import pickle
    import subprocess
    import sys
    from pathlib import Path

    from conftest import default_robot, load_six_dof

    robots = {"space_robot": default_robot(), "six_dof": load_six_dof()}
    runs, jobs = {}, []
    for key, robot in robots.items():
        for solver in SOLVER_NAMES:
            for case in SETTING_CASES:
                planner, targets, samples = _closed_loop(robot, solver, case)
                runs[(key, solver, case)] = (robot, planner, samples)
                jobs.append(
                    (key, planner.settings, planner.lower.copy(), planner.upper.copy(),
                     targets, [(q, prev) for q, prev, _ in samples])
                )  # fmt: skip
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    tests_dir = str(Path(__file__).parent)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, (tests_dir, env.get("PYTHONPATH"))))
    child = subprocess.run(
        [sys.executable, "-c", _INTERPRETED_SCRIPT],
        input=pickle.dumps(jobs),
        capture_output=True,
        env=env,
        timeout=1800,
    )
    assert child.returncode == 0, child.stderr.decode()[-2000:]
    results = pickle.loads(child.stdout)
    return {key: (*runs[key], rows) for key, rows in zip(runs, results, strict=True)}


@pytest.mark.parametrize("robot_key", ["space_robot", "six_dof"])
@pytest.mark.parametrize("solver", SOLVER_NAMES)
@pytest.mark.parametrize("case", list(SETTING_CASES))
def test_compiled_step_equals_interpreted(interpreted_runs, robot_key, solver, case):
    """Compiled and interpreted runs of the law give the same step at 80 closed-loop states.

    The interpreted run measures the state with pinocchio (centroidal map, joint
    Jacobians, poses) and coal (every distance), and its linear algebra is LAPACK; the
    compiled one has its own kinematics, closed forms and GJK, and hand-written SVD,
    LU and Cholesky. θ̇ agrees to 1e-9 rad/s, or 1e-9 relative where a law is unbounded
    (rns-strict without the hard stage), times κ(J_g P) for rns-strict's undamped
    inverse: both solve the same equations, the SVDs differ in method (~1e-13), coal's
    witness points on curved surfaces are ~1e-5 m off at its 1e-10 gap (so clearance
    rows are compared with 1e-4: see test_gjk_and_coal_give_the_same_commands); every
    reported activation and the margins of active rows to the same tolerance.
    """
    robot, planner, samples, rows = interpreted_runs[(robot_key, solver, case)]
    engaged = active = 0
    for (q, _, a), b in zip(samples, rows, strict=True):
        dtheta, omega, att_err, ee_err, names, activation, margin, hard, out_of_reach, res = b
        clearance_active = any(
            h > 0 and "clearance" in n for n, h in zip(names, activation, strict=True)
        )
        base = 1e-4 if clearance_active else 1e-9
        tol = base * _conditioning(robot, q, solver)
        np.testing.assert_allclose(a.dtheta, dtheta, rtol=1e-9, atol=tol)
        np.testing.assert_allclose(a.omega_base_world, omega, rtol=1e-9, atol=tol)
        np.testing.assert_allclose(a.attitude_error, att_err, atol=1e-12)
        np.testing.assert_allclose(a.ee_position_error, ee_err, atol=1e-12)
        assert a.constraints.names == names
        np.testing.assert_allclose(a.constraints.activation, activation, atol=max(tol, 1e-6))
        on = activation > 0
        np.testing.assert_allclose(a.constraints.margin[on], margin[on], atol=max(tol, 1e-6))
        assert a.ee_out_of_reach == out_of_reach
        engaged += a.hard_stage_engaged
        active += int(on.sum())
    if case != "no-constraints":
        assert active > 0  # constraint rows were exercised
    if case != "no-hard-stage" and solver.startswith("hybrid"):
        assert engaged > 0  # and so was the hard stage (other laws may never need it)


def _conditioning(robot, q: np.ndarray, solver: str) -> float:
    """1, or for rns-strict (undamped ``(J_g P)⁺``) ``1 + κ(J_g P)``: round-off
    differences between two SVDs are amplified by the condition number there."""
    if solver != "rns-strict":
        return 1.0
    from oracle import compute_kinematics

    kin = compute_kinematics(robot, q)
    sigma = np.linalg.svd(kin.J_g[:3] @ kin.P, compute_uv=False)
    return 1.0 + float(sigma[0] / max(sigma[-1], 1e-300))


def test_settings_changes_reach_the_compiled_path(space_robot):
    """A setting changed in place is used at the next step (packed values re-read).

    Compared on the law's command: from rest the acceleration limit would cap both."""
    planner = Planner(space_robot)
    q = space_robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + np.array([0.2, 0.0, 0.0])
    fast = planner.step(q, targets, 1e-3).dtheta_law
    planner.settings.ee_max_speed = 0.01
    slow = planner.step(q, targets, 1e-3).dtheta_law
    assert np.linalg.norm(slow) < 0.5 * np.linalg.norm(fast)


# --- simulator --------------------------------------------------------------------
def _twists(rng: np.random.Generator) -> list[np.ndarray]:
    """Random twists at every scale the series branches and closed forms meet."""
    out = []
    for scale in (3.0, 1.0, 0.1 * 1.01, 0.1 * 0.99, 1e-2, 1e-4, 1e-9, 0.0):
        u = rng.normal(size=6)
        u[3:] *= scale / max(np.linalg.norm(u[3:]), 1e-300)
        out.append(u)
    return out


def _right_jacobian_series(u: np.ndarray) -> np.ndarray:
    """``J_r(ξ) = Σ_k (−ad_ξ)^k / (k + 1)!``: an independent reference, no cancellation."""
    import math

    ad = np.zeros((6, 6))
    ad[:3, :3] = ad[3:, 3:] = pin.skew(u[3:])
    ad[:3, 3:] = pin.skew(u[:3])
    out, term = np.zeros((6, 6)), np.eye(6)
    for k in range(60):
        out += term / math.factorial(k + 1)
        term = term @ (-ad)
    return out


def test_se3_exp_and_right_jacobian():
    """exp6 vs pinocchio to 1e-12; Jexp6 vs the ad-series to 1e-13 at every scale.

    pinocchio's own Jexp6 loses accuracy between rotation angles ~1e-4 and 0.1 (3.8e-8
    at 1e-3: cancellation in its closed form), so it is the reference only outside that
    band; inside, the series is.
    """
    from space_teleop.planner.kernels import dynamics as kd

    rng = np.random.default_rng(6)
    for _ in range(20):
        for u in _twists(rng):
            R, p = kd.exp6(u)
            M = pin.exp6(u)
            np.testing.assert_allclose(R, M.rotation, atol=1e-12)
            np.testing.assert_allclose(p, M.translation, atol=1e-12)
            J = kd.jexp6(u)
            np.testing.assert_allclose(J, _right_jacobian_series(u), atol=1e-13)
            angle = np.linalg.norm(u[3:])
            if angle >= 0.1 or angle <= 1e-5:
                np.testing.assert_allclose(J, pin.Jexp6(u), atol=1e-12)


def test_centroidal_map_and_integrate_match_pinocchio(robot):
    """A_G to 1e-12 relative; q ⊕ u to 1e-12 (quaternion sign kept nearest the input)."""
    from space_teleop.planner.kernels import dynamics as kd

    tables = Simulator(robot).tables
    jt = Planner(robot).table_arrays
    rng = np.random.default_rng(7)
    data = robot.model.createData()
    for _ in range(10):
        q = random_q(robot, rng)
        A = kd.centroidal_map(q, tables)
        A_ref = pin.computeCentroidalMap(robot.model, data, q)
        np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-12 * np.abs(A_ref).max())
        u = rng.normal(scale=0.5, size=robot.nv)
        q_next = kd.integrate(q, u, jt["kind"], jt["idx_q"], jt["idx_v"])
        np.testing.assert_allclose(q_next, pin.integrate(robot.model, q, u), atol=1e-12)


def test_compiled_simulator_equals_python_simulator(robot):
    """2 000 steps at 1 kHz of a random held joint velocity (ZOH): both paths stay within
    1e-12 of each other in q (the same RKMK4 arithmetic, reordered)."""
    fast, slow = Simulator(robot), Simulator(robot, compiled=False)
    rng = np.random.default_rng(8)
    motion = SmoothMotion(robot, rng)
    q_fast = q_slow = random_q(robot, rng)
    for k in range(2000):
        dtheta = motion(k * 1e-3)
        q_fast = fast.step(q_fast, dtheta, 1e-3)
        q_slow = slow.step(q_slow, dtheta, 1e-3)
    np.testing.assert_allclose(q_fast, q_slow, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.integers(0, 2**32 - 1))
def test_symmetric_eigenvalues_match_lapack(n, seed):
    """Eigenvalues of a symmetric matrix to 1e-12·‖G‖, descending (Jacobi is backward
    stable: the rotations are orthogonal)."""
    B = np.random.default_rng(seed).normal(size=(n, n))
    G = B + B.T
    values = linalg.symmetric_eigenvalues(G)
    ref = np.linalg.eigvalsh(G)[::-1]
    scale = max(float(np.abs(ref).max()), 1e-300)
    np.testing.assert_allclose(values, ref, rtol=0, atol=1e-12 * scale)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 6).flatmap(
        lambda m: st.integers(1, 12).flatmap(lambda n: arrays(float, (m, n), elements=finite))
    )
)
def test_gram_singular_values_match_lapack(A):
    """The damping's spectra: σ² to 1e-12·σ_max², so each σ to 1e-6·σ_max absolutely
    (squaring: a σ near zero is known to about √ε σ_max), and a well-separated σ to
    1e-10 relative (above 1e-2 σ_max)."""
    sigma = linalg.gram_singular_values(A)
    ref = np.linalg.svd(A, compute_uv=False)
    scale = max(float(ref[0]), 1e-300)
    assert sigma.shape == ref.shape
    np.testing.assert_allclose(sigma**2, ref**2, rtol=0, atol=1e-12 * scale**2)
    np.testing.assert_allclose(sigma, ref, rtol=0, atol=1e-6 * scale)
    big = ref > 1e-2 * scale
    np.testing.assert_allclose(sigma[big], ref[big], rtol=1e-10)


def test_gram_singular_values_of_a_jacobian_at_the_damping_threshold():
    """Where the damping acts (σ_k ≈ 1e-3–5e-2 of a unit-scale J), the Gram route agrees
    with the SVD to 1e-11 absolutely: the variable damping sees the same number."""
    rng = np.random.default_rng(1)
    U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 3)))
    for small in (5e-2, 1e-2, 1e-3):
        A = U @ np.diag([1.3, 0.4, small]) @ V.T
        np.testing.assert_allclose(
            linalg.gram_singular_values(A), np.linalg.svd(A, compute_uv=False), atol=1e-11
        )
    assert np.all(linalg.gram_singular_values(np.zeros((3, 7))) == 0.0)


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 8), st.integers(0, 2**32 - 1), st.floats(-0.5, 2.0))
def test_eigenvalues_exceed_agrees_with_the_spectrum(n, seed, where):
    """A Cholesky of ``G − floor I`` succeeds exactly when λ_min(G) > floor, away from
    the boundary by more than round-off (1e-12 ‖G‖: Cholesky is backward stable)."""
    B = np.random.default_rng(seed).normal(size=(n, n))
    G = B @ B.T
    values = np.linalg.eigvalsh(G)
    floor = values[0] * where  # below, at or above the smallest eigenvalue
    if abs(values[0] - floor) <= 1e-12 * values[-1]:
        return
    assert linalg.eigenvalues_exceed(G, floor) == (values[0] > floor)


def test_eigenvalues_exceed_is_false_for_nan():
    assert not linalg.eigenvalues_exceed(np.full((3, 3), np.nan), 0.0)
