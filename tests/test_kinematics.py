"""FK (DH vs Drake), Jacobians, parent → children samples, de-duplication, sample files (SPEC §3)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modrob_drake.formation import ModuleSpec, manipulator, quadruped, snake
from modrob_drake.kinematics import (DhChain, DrakeChainFk, chain_fk, deduplicate,
                                     generate_samples, load_samples, sample_joint_tuples,
                                     samples_from_parent, save_samples)

FORMATIONS = [manipulator(1), manipulator(2), manipulator(3), snake(1), snake(2), snake(3)]


def _tuples(f, count, seed):
    q = sample_joint_tuples(f, count, seed)
    lim = f.module.joint_limit
    # Include the corners of the joint box (the limits themselves).
    return np.vstack([q, np.full(f.num_joints, lim), np.full(f.num_joints, -lim)])


@pytest.mark.parametrize("formation", FORMATIONS, ids=lambda f: f.name)
def test_dh_fk_matches_drake_plant(formation):
    q = _tuples(formation, 60, seed=1)
    dh = DhChain(formation).module_ends(q)
    drake = DrakeChainFk(formation).module_ends(q)
    assert dh.shape == (q.shape[0], formation.num_modules, 3)
    assert np.abs(dh - drake).max() <= 1e-9
    # Not a degenerate agreement: the working point really moves.
    assert np.ptp(dh[:, -1], axis=0).max() > formation.module.size / 4


def test_dh_fk_matches_drake_for_two_joint_modules():
    f = snake(3, ModuleSpec(joints=2, size=0.07))
    q = _tuples(f, 30, seed=2)
    assert np.abs(DhChain(f).module_ends(q) - DrakeChainFk(f).module_ends(q)).max() <= 1e-9


@pytest.mark.parametrize("formation", [manipulator(2), manipulator(3), snake(3)],
                         ids=lambda f: f.name)
def test_dh_jacobian_matches_drake(formation):
    q = _tuples(formation, 40, seed=3)
    p, J = DhChain(formation).end_point_and_jacobian(q)
    J_drake = DrakeChainFk(formation).jacobian(q)
    assert J.shape == (q.shape[0], 3, formation.num_joints)
    assert np.abs(J - J_drake).max() <= 1e-9
    assert np.abs(J).max() > 0.05


def test_manipulator_dh_table_is_the_module_geometry():
    s = 0.1
    P = DhChain(manipulator(3)).params
    # yaw axis, then two pitch axes one module apart (common normals of length s).
    np.testing.assert_allclose(P.a, [0.0, s, s], atol=1e-12)
    np.testing.assert_allclose(np.abs(P.alpha), [0.0, np.pi / 2, 0.0], atol=1e-12)
    np.testing.assert_allclose(P.d, 0.0, atol=1e-12)
    # Straight arm: working point at 2.5 modules along +x of m0.
    np.testing.assert_allclose(DhChain(manipulator(3)).end_point(np.zeros(3))[0],
                               [2.5 * s, 0, 0], atol=1e-12)


def test_tree_formation_is_rejected():
    with pytest.raises(ValueError, match="not a chain"):
        DhChain(quadruped())


def test_joint_tuples_are_seeded_and_within_limits():
    f = manipulator(3)
    a = sample_joint_tuples(f, 500, seed=7)
    b = sample_joint_tuples(f, 500, seed=7)
    c = sample_joint_tuples(f, 500, seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    lim = f.module.joint_limit
    assert np.all(np.abs(a) <= lim)
    assert a.min() < -0.9 * lim and a.max() > 0.9 * lim


@pytest.mark.parametrize("parent", [manipulator(3), snake(3)], ids=lambda f: f.name)
def test_children_samples_equal_fk_of_the_child_itself(parent):
    q = sample_joint_tuples(parent, 200, seed=4)
    samples = samples_from_parent(parent, q, method="dh", dedup_decimals=None)
    assert list(samples) == [parent.name] + [c.name for c in parent.children()]
    for child in parent.children():
        s = samples[child.name]
        k = child.num_joints
        np.testing.assert_array_equal(s.q, q[:, :k])
        # The child's own model, through the other FK method.
        p_child = DrakeChainFk(child).end_point(s.q)
        assert np.abs(s.p - p_child).max() <= 1e-9
        assert s.parent == parent.name and s.formation == child.name


def test_deduplicate_removes_exactly_the_repeats():
    rng = np.random.default_rng(0)
    cells = rng.choice(1000, size=40, replace=False)
    centres = np.stack([cells % 10, (cells // 10) % 10, cells // 100], axis=1) * 0.01
    # 120 points: each a random cell, jittered well inside the cell (rounds to its centre).
    which = rng.integers(0, 40, size=120)
    p = centres[which] + rng.uniform(-0.004, 0.004, size=(120, 3))
    kept = deduplicate(p, 2)
    expected = sorted(int(np.flatnonzero(which == c)[0]) for c in np.unique(which))
    assert kept.tolist() == expected
    assert len(kept) == len(np.unique(which)) < 120


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(-5, 5), st.integers(-5, 5), st.integers(-5, 5)),
                min_size=1, max_size=60))
def test_deduplicate_property(cells):
    p = np.array(cells, dtype=float) * 0.01 + 0.001
    kept = deduplicate(p, 2)
    r = np.round(p, 2)
    # Kept rows are pairwise distinct after rounding, and every dropped row repeats an earlier kept one.
    assert len({tuple(x) for x in r[kept]}) == len(kept)
    kept_set = set(kept.tolist())
    seen = set()
    for i, row in enumerate(map(tuple, r)):
        assert (i in kept_set) == (row not in seen)
        seen.add(row)


def test_dedup_shrinks_the_one_module_set():
    s = generate_samples("manipulator-3", tuples=2000, seed=0)
    # One yaw joint: the working point lies on a 0.05 m arc, a few dozen centimetre cells.
    assert len(s["manipulator-1"]) < 60
    assert len(s["manipulator-3"]) > 1500
    assert all(v.tuples_drawn == 2000 for v in s.values())


def test_samples_file_roundtrip_and_validation(tmp_path):
    s = generate_samples("manipulator-2", tuples=300, seed=5, method="drake")["manipulator-2"]
    path = save_samples(s, tmp_path / "m2.samples.npz")
    back = load_samples(path, "manipulator-2")
    np.testing.assert_array_equal(back.q, s.q)
    np.testing.assert_array_equal(back.p, s.p)
    assert (back.formation, back.joint_names, back.seed, back.fk_method, back.dedup_decimals) == \
        ("manipulator-2", ("m0_joint", "m1_joint"), 5, "drake", 2)
    with pytest.raises(ValueError, match="manipulator-3"):
        load_samples(path, "manipulator-3")
    bad = tmp_path / "bad.npz"
    np.savez(bad, q=s.q)
    with pytest.raises(ValueError, match="not an IK sample file"):
        load_samples(bad)
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_chain_fk_rejects_unknown_method():
    with pytest.raises(ValueError, match="method"):
        chain_fk("manipulator-2", "numerical")


# ------------------------------------------------- single-configuration FK, canonical branch
@pytest.mark.parametrize("formation", [manipulator(1), manipulator(2), manipulator(3), snake(3),
                                       snake(2, ModuleSpec(joints=2, size=0.07))],
                         ids=lambda f: f"{f.name}-{f.num_joints}j")
def test_single_configuration_fk_matches_the_batched_dh(formation):
    chain = DhChain(formation)
    q = _tuples(formation, 25, seed=9)
    p, J = chain.end_point_and_jacobian(q)
    for b in range(q.shape[0]):
        p1, cols = chain.end_point_and_jacobian_single(q[b].tolist())
        np.testing.assert_allclose(p1, p[b], rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.array(cols).T, J[b], rtol=0, atol=1e-14)


def test_canonical_solution_does_not_depend_on_the_drawn_branch():
    """Two different solutions of one end point (elbow up / down) give one canonical tuple."""
    from modrob_drake.kinematics import canonical_solutions, refine_ik

    f = manipulator(3)
    chain = DhChain(f)
    q_a = sample_joint_tuples(f, 400, seed=11)
    p = chain.end_point(q_a)
    # The other elbow: refine from the mirrored elbow (q3 -> -q3, q2 shifted back).
    start = q_a * np.array([1.0, 1.0, -1.0]) + np.array([0.0, 1.0, 0.0]) * q_a[:, 2:3]
    res = refine_ik(chain, p, start, tol=1e-11, max_iters=200)
    q_b = res.q
    other = res.converged & (np.abs(q_b - q_a).max(axis=1) > 0.05)
    assert other.mean() > 0.5  # most end points have a second solution within the limits
    c_a = canonical_solutions(f, p, q_a)
    c_b = canonical_solutions(f, p[other], q_b[other])
    np.testing.assert_allclose(c_a[other], c_b, atol=1e-6)
    # Canonical tuples reach the same points, inside the limits, elbow angle the larger one.
    assert np.linalg.norm(chain.end_point(c_a) - p, axis=1).max() <= 1e-9
    assert np.all(np.abs(c_a) <= f.module.joint_limit + 1e-12)
    assert np.all(c_a[other, 2] >= np.maximum(q_a[other, 2], q_b[other, 2]) - 1e-6)
    # Some drawn tuples were on the other branch: the targets really changed.
    assert np.mean(np.abs(c_a - q_a).max(axis=1) > 0.05) > 0.2


@pytest.mark.parametrize("name", ["manipulator-1", "manipulator-2"])
def test_canonical_targets_equal_drawn_where_ik_is_unique(name):
    drawn = generate_samples(name, tuples=600, seed=2, children=False)[name]
    canon = generate_samples(name, tuples=600, seed=2, children=False, targets="canonical")[name]
    assert canon.targets == "canonical" and drawn.targets == "drawn"
    np.testing.assert_array_equal(canon.p, drawn.p)
    assert np.abs(canon.q - drawn.q).max() < 1e-6


def test_canonical_samples_file_roundtrip_and_children(tmp_path):
    s = generate_samples("manipulator-3", tuples=300, seed=4, targets="canonical")
    assert all(v.targets == "canonical" for v in s.values())
    for name, v in s.items():  # children too: every formation's own canonical solutions
        assert np.linalg.norm(chain_fk(name).end_point(v.q) - v.p, axis=1).max() <= 1e-9
    path = save_samples(s["manipulator-3"], tmp_path / "m3.samples.npz")
    back = load_samples(path, "manipulator-3")
    assert back.targets == "canonical"
    np.testing.assert_array_equal(back.q, s["manipulator-3"].q)
    # A file written before the option (no `targets` entry) holds drawn tuples.
    with np.load(path) as z:
        old = {k: z[k] for k in z.files if k != "targets"}
    np.savez(tmp_path / "old.npz", **old)
    assert load_samples(tmp_path / "old.npz").targets == "drawn"
    with pytest.raises(ValueError, match="targets"):
        generate_samples("manipulator-2", tuples=10, targets="mean")
