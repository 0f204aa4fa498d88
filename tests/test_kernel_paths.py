"""The kernels' fast paths against the plain computation they replace.

The decomposition takes shortcuts that only change how fast it is: Pᵢ₋₁ kept factored, the posture level's
basis of range(Pᵢ₋₁) seeded from its last singular vectors or its Jacobi rotations warm-started from the
last call, all rows decomposed when no direction above is fully active, diagonal gains applied as
diagonals. Each must give what the direct computation gives.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from srwbc_viz.control import TRANSITIONS, code_of, kernel
from srwbc_viz.perf.bench import moving_trajectory

MODES = TRANSITIONS


def reference_decomposition(J, M, off, delta, width, mode):
    """(8), (17), (18) in NumPy, level by level as the paper writes them: Ĵᵢ = Jᵢ L⁻ᵀ Pᵢ₋₁, its SVD
    (LAPACK), rank at RANK_RTOL of max(σ_max, the level's largest row norm of Jᵢ L⁻ᵀ), shaped
    J̄ᵢ^# = L⁻ᵀ Vᵢ AΣ⁻¹ Uᵢᵀ, Pᵢ = Pᵢ₋₁ − Vᵢ A Vᵢᵀ."""
    n = M.shape[0]
    L = np.linalg.cholesky(M)
    LinvT = np.linalg.inv(L).T
    P = np.eye(n)
    sig, act, rank, Jsh = np.zeros(off[-1]), np.zeros(off[-1]), [], np.zeros((n, off[-1]))
    for i in range(len(off) - 1):
        s = slice(off[i], off[i + 1])
        U, sv, Vt = np.linalg.svd(J[s] @ LinvT @ P, full_matrices=False)
        scale = max(sv[0], np.linalg.norm(J[s] @ LinvT, axis=1).max())
        p = int(np.count_nonzero(sv > kernel.RANK_RTOL * scale)) if sv[0] > 0 else 0
        a = np.array([kernel.activation(x, delta[i], width[i], code_of(mode)) for x in sv[:p]])
        sig[off[i] : off[i] + p], act[off[i] : off[i] + p] = sv[:p], a
        rank.append(p)
        V = Vt[:p].T
        Jsh[:, s] = LinvT @ V @ np.diag(a / sv[:p]) @ U[:, :p].T
        P = P - V @ np.diag(a) @ V.T
    return sig, act, np.array(rank), Jsh


def assert_same_decomposition(d, sig, act, rank, Jsh, tol=1e-9):
    assert np.array_equal(d.rank, rank), (d.rank, rank)
    for i in range(d.levels):
        s = slice(d.off[i], d.off[i + 1])
        scale = np.abs(sig[s]).max() + 1e-300
        assert np.abs(d.sig[s] - sig[s]).max() <= tol * scale, i
    assert np.abs(d.act - act).max() <= tol
    assert np.abs(d.Jsharp_all - Jsh).max() <= tol * (np.abs(Jsh).max() + 1.0)


@pytest.mark.parametrize("mode", MODES)
def test_decomposition_equals_a_plain_numpy_reference(make_controller, random_states, mode):
    """At random and near-singular states, with the paper's thresholds and with wide activation ramps
    (fractional activations on several levels, so Pᵢ₋₁ is no projector): σ, activations, ranks and
    the shaped J̄^# of the kernel equal those of the NumPy reference."""
    for tasks in (
        None,
        {
            name: {"activation_width_ratio": 0.9, "max_reflected_inertia": mri}
            for name, mri in (
                ("right_tcp_orientation", 0.5),
                ("left_tcp_orientation", 0.5),
                ("right_tcp_position", 8.0),
                ("posture", 3.0),
            )
        },
    ):
        ctrl = make_controller(tasks=tasks, transition=mode)
        fractional = 0
        for q, _dq in random_states:
            d = ctrl.decompose_at(q)
            a = d.act[d.sig > 0]
            fractional += bool(np.any((a > 0) & (a < 1)))
            ref = reference_decomposition(d.J, d.M, d.off, ctrl.thresholds, ctrl.workspace.width, mode)
            assert_same_decomposition(d, *ref)
        if tasks is not None and mode != "hard":
            assert fractional >= 4  # the non-projector paths ran


@pytest.mark.parametrize("mode", MODES)
def test_a_posture_task_in_another_joint_order_equals_the_reference(make_controller, robot, mode):
    """A posture task over all joints listed in another order than the model's (Jᵢ = Π, a permutation,
    as ``srwbc-viz init`` writes TIAGo's; the fast identity paths with qidx/qinv): along a moving
    trajectory, the warm-started steps' σ, activations, ranks and J̄^# equal the NumPy reference."""
    from srwbc_viz.control import Controller

    base = make_controller(transition=mode)
    specs = [t.spec for t in base.tasks]
    posture = specs[-1]
    joints = list(base.tasks[-1].joints)
    order = np.random.default_rng(2).permutation(len(joints))

    def permuted(x):
        a = np.asarray(x, dtype=float)
        return a.tolist() if a.ndim == 0 else (a[order] if a.ndim == 1 else a[np.ix_(order, order)]).tolist()

    specs[-1] = dataclasses.replace(
        posture,
        options={**posture.options, "joints": [joints[k] for k in order]},
        stiffness=permuted(posture.stiffness),
        damping=permuted(posture.damping),
    )
    ctrl = Controller(robot.pin_model, specs, base.params)
    assert ctrl.workspace.identity[-1] == 1 and not ctrl.tasks[-1].is_identity
    for k, (t, q, dq) in enumerate(moving_trajectory(robot.q_home, 300)):
        ctrl.step(q, dq, t)
        if k % 30 == 29:
            d = ctrl.decomposition()
            ref = reference_decomposition(d.J, d.M, d.off, ctrl.thresholds, ctrl.workspace.width, mode)
            assert_same_decomposition(d, *ref)


@pytest.mark.parametrize("mode", MODES)
def test_warm_started_steps_equal_cold_decompositions(make_controller, robot, mode):
    """Along the bench's moving trajectory with a task disabled and enabled again: the decomposition of
    each step (warm starts: the seeded posture basis, rotations from the last call) equals a cold one
    at the same state (``decompose_at``: identity start, range_basis), and the reference. Both warm
    paths are taken along the way."""
    ctrl = make_controller(transition=mode)
    last = len(ctrl.tasks) - 1
    warm = {1: 0, 3: 0}
    for k, (t, q, dq) in enumerate(moving_trajectory(robot.q_home, 1200)):
        if k == 200:
            ctrl.set_enabled("left_tcp_orientation", False)
        if k == 700:
            ctrl.set_enabled("left_tcp_orientation", True)
        before = int(ctrl.workspace.warm[last])
        ctrl.step(q, dq, t)
        if before in warm and ctrl.workspace.dims[last] > 0:
            warm[before] += 1
        if k % 25:
            continue
        d = ctrl.decomposition()
        cold = ctrl.decompose_at(q)
        assert_same_decomposition(d, cold.sig, cold.act, cold.rank, cold.Jsharp_all)
        ref = reference_decomposition(d.J, d.M, d.off, ctrl.thresholds, ctrl.workspace.width, mode)
        assert_same_decomposition(d, *ref)
    if mode == "dls":
        assert warm == {1: 0, 3: 0}  # no direction fully active: the posture level takes all its rows
    else:
        assert warm[1] > 100 and (mode == "hard" or warm[3] > 100), warm


def test_diagonal_gains_path_equals_the_full_product(make_controller, robot):
    """K̄ᵢ, D̄ᵢ applied as diagonals (``diag_gains``) give the torques of the full m×m products."""
    fast, full = make_controller(), make_controller()
    assert np.all(fast.workspace.diag_gains == 1)
    full.workspace.diag_gains[:] = 0
    rng = np.random.default_rng(3)
    for t, q, dq in moving_trajectory(robot.q_home, 60):
        f_ext = rng.normal(0, 5.0, fast.msum)
        a = fast.step(q, dq, t, f_ext=f_ext).tau
        b = full.step(q, dq, t, f_ext=f_ext).tau
        assert np.allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())


def test_set_gains_marks_a_full_matrix(make_controller):
    """A non-diagonal K̄ᵢ turns the diagonal shortcut off for its level (and only there)."""
    ctrl = make_controller()
    i = ctrl.index("right_tcp_position")
    ctrl.set_gains(i, stiffness=[[1000.0, 50.0, 0.0], [50.0, 1000.0, 0.0], [0.0, 0.0, 1000.0]])
    assert ctrl.workspace.diag_gains[i] == 0
    assert np.all(np.delete(ctrl.workspace.diag_gains, i) == 1)


def test_rigid_body_terms_equal_pinocchio(make_controller, random_states):
    """The kernel's dynamics of the tree (``rigid_body_terms``: M with the armature, the Christoffel
    Coriolis matrix C, g, the WORLD joint Jacobians and their time variation, the task frames'
    placements) equal Pinocchio's crba, computeCoriolisMatrix, computeGeneralizedGravity and
    updateFramePlacement, here and on the example robots without mimic joints (TIAGo: planar base,
    prismatic torso, hands; with mimic joints Pinocchio computes them)."""
    from srwbc_viz.perf import bench

    controllers = [make_controller()]
    if bench.example_robot_data_dir() is not None:
        scaling = [bench.scaling_controller(r)[0] for r in bench.SCALING_ROBOTS if r.urdf is not None]
        assert all(c.dyn.tree_in_kernel != c.dyn.mimic for c in scaling)
        controllers += [c for c in scaling if c.dyn.tree_in_kernel]
        assert len(controllers) >= 2
    rng = np.random.default_rng(5)
    for ctrl in controllers:
        assert ctrl.dyn.tree_in_kernel
        ws, dyn = ctrl.workspace, ctrl.dyn
        for _ in range(6):
            q = rng.uniform(-1.5, 1.5, ctrl.n)
            dq = rng.normal(0.0, 1.0, ctrl.n)
            dyn.update(q, dq)
            ref = {name: getattr(dyn, name).copy() for name in ("M", "C", "g", "Jw", "dJw", "T")}
            for name in ref:
                getattr(ws, name)[...] = 0.0
            kernel.rigid_body_terms(ws.struct, q, dq)
            for name, value in ref.items():
                scale = np.abs(value).max()
                assert np.allclose(getattr(ws, name), value, rtol=0, atol=1e-13 * scale), (ctrl.n, name)


def test_step_with_the_tree_in_the_kernel_equals_pinocchios_path(make_controller, robot):
    """Controller steps with the dynamics terms from the kernel equal steps with them from Pinocchio
    (the path taken when Python needs them first)."""
    fast, slow = make_controller(), make_controller()
    slow.kernel_tree = False
    for t, q, dq in moving_trajectory(robot.q_home, 80):
        a, b = fast.step(q, dq, t), slow.step(q, dq, t)
        assert np.allclose(a.tau, b.tau, rtol=0, atol=1e-11 * np.abs(b.tau).max())
        assert np.allclose(a.diagnostics.error, b.diagnostics.error, rtol=0, atol=1e-12)


@pytest.mark.parametrize("levels", ["all", "few", "tiago"])
def test_warm_paths_survive_switches_resets_and_repeated_calls(make_controller, robot, levels):
    """Transition modes switched, tasks disabled and enabled, resets, and extra decompositions of the
    same state in between (which must not disturb the seeds' history): every step still equals a cold
    decomposition at its state, and stays finite. With only the platform and one hand above the
    posture level (``few``), the posture's J̄^# is built from the complement of the fully active
    directions above (fewer than its own)."""
    from srwbc_viz.control import Controller

    q_home = robot.q_home
    if levels == "few":
        base = make_controller()
        keep = ("platform", "right_tcp_position", "posture")
        ctrl = Controller(robot.pin_model, [t.spec for t in base.tasks if t.name in keep], base.params)
    elif levels == "tiago":  # 40 posture directions, most of them in hands no task above touches
        from srwbc_viz.perf import bench

        if bench.example_robot_data_dir() is None:
            pytest.skip("example-robot-data is not installed")
        ctrl, q_home = bench.scaling_controller(next(r for r in bench.SCALING_ROBOTS if r.name == "tiago_hands"))
        # (init's hierarchy with its self-collision level: decompose_at evaluates it from the step's own pair
        # measurements, row order and M⁻¹, so its rows are the step's at the same state)
        assert any(t.kind == "self_collision" for t in ctrl.tasks)
    else:
        ctrl = make_controller()
    rng = np.random.default_rng(11)
    names = ctrl.task_names
    collision = [i for i, t in enumerate(ctrl.tasks) if t.kind == "self_collision"]
    compared_rows = 0  # self-collision rows compared with decompose_at's
    for k, (t, q, dq) in enumerate(moving_trajectory(q_home, 900)):
        if k % 150 == 0:
            ctrl.set_transition(MODES[(k // 150) % 3])
            ctrl.reset()
        if k % 90 == 45:
            ctrl.set_enabled(names[rng.integers(0, len(names) - 1)], bool(rng.integers(0, 2)))
        if k % 240 == 200:
            ctrl.reset()
        ctrl.step(q, dq, t)
        if k % 7 == 3:  # an extra call at the same state, as a bench or a test would make
            kernel.decompose(ctrl.workspace.struct, code_of(ctrl.params.transition))
        d = ctrl.decomposition()
        assert np.all(np.isfinite(d.sig)) and np.all(np.isfinite(d.Jsharp_all)), k
        if k % 9 == 0:
            cold = ctrl.decompose_at(q)
            assert_same_decomposition(d, cold.sig, cold.act, cold.rank, cold.Jsharp_all)
            compared_rows += sum(int(d.rank[i]) for i in collision)
    if levels == "tiago":  # (the comparison covers the level's rows: pairs come into their band on the way)
        assert compared_rows > 0
