"""Value iteration, MaxEnt IRL (against a dense reference) and behavioural cloning."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

import dense_reference as dense
from helpers import make_demo, make_world
from lfdtui.explain import summarise_rollouts
from lfdtui.learn import BehaviouralCloning, MaxEntIRL, make_learner
from lfdtui.learn.maxent import MaxEntObjective, flatten_demonstrations, neighbour_pairs
from lfdtui.learn.planning import greedy_policy, transition_matrix, value_iteration
from lfdtui.sim.driving import drive
from lfdtui.world import GridWorld, load_map

UP, DOWN, LEFT, RIGHT = range(4)


def q_by_state(world: GridWorld, q: np.ndarray) -> np.ndarray:
    """Q as (S, A), whichever of (S, A) or (A, S) value_iteration returns (maps here have
    S != 4)."""
    S, A = world.n_states, world.n_actions
    assert S != A and q.shape in ((S, A), (A, S))
    return q if q.shape == (S, A) else q.T


_probe = make_world("..P", slip=0.0)
Q_IS_ACTION_MAJOR = value_iteration(_probe, np.zeros(3))[1].shape == (4, 3)


def greedy_on(q_sa: np.ndarray) -> np.ndarray:
    """greedy_policy on a Q given as (S, A), in the layout value_iteration uses."""
    return greedy_policy(q_sa.T if Q_IS_ACTION_MAJOR else q_sa)


# --- value iteration ------------------------------------------------------------------------


def test_value_iteration_closed_form_on_a_chain():
    world = make_world(".......P", slip=0.0)  # goal at state 7
    reward = np.zeros(8)
    reward[7] = 1.0
    v, q, _ = value_iteration(world, reward, discount=0.9)
    q = q_by_state(world, q)
    expected = 10.0 * 0.9 ** np.arange(7, -1, -1)  # V(goal) = 1 / (1 - 0.9); 0.9^d * 10
    np.testing.assert_allclose(v, expected, rtol=0, atol=1e-7)
    policy = greedy_on(q)
    np.testing.assert_array_equal(policy[:7], RIGHT)
    # Q by hand: up/down bump (stay), left moves back (or bumps at the left end)
    for s in range(7):
        assert q[s, UP] == pytest.approx(0.9 * v[s], abs=1e-7)
        assert q[s, DOWN] == pytest.approx(0.9 * v[s], abs=1e-7)
        assert q[s, LEFT] == pytest.approx(0.9 * v[max(s - 1, 0)], abs=1e-7)
        assert q[s, RIGHT] == pytest.approx(0.9 * v[s + 1], abs=1e-7)
    assert q[7] == pytest.approx([10.0] * 4, abs=1e-7)


def test_value_iteration_closed_form_with_slip():
    world = make_world(".P", slip=0.2)
    v, q, _ = value_iteration(world, np.array([0.0, 1.0]), discount=0.9)
    q = q_by_state(world, q)
    # right: V0 = 0.9 (0.8 * 10 + 0.2 * V0)  =>  V0 = 7.2 / 0.82
    assert v[0] == pytest.approx(7.2 / 0.82, abs=1e-7)
    # up: 0.8 bump + 0.1 slip left (bump) stay, 0.1 slip right onto the goal
    assert q[0, UP] == pytest.approx(0.9 * (0.9 * v[0] + 0.1 * 10.0), abs=1e-7)
    assert q[0, LEFT] == pytest.approx(0.9 * v[0], abs=1e-7)
    assert greedy_on(q)[0] == RIGHT


def test_value_iteration_stops_within_tolerance_and_counts_iterations():
    world = make_world(".......P", slip=0.0)
    reward = np.zeros(8)
    reward[7] = 1.0
    v_loose, _, it_loose = value_iteration(world, reward, tolerance=1e-2)
    v_tight, _, it_tight = value_iteration(world, reward, tolerance=1e-10)
    exact = 10.0 * 0.9 ** np.arange(7, -1, -1)
    assert np.abs(v_loose - exact).max() <= 1e-2
    assert np.abs(v_tight - exact).max() <= 1e-10
    assert it_loose < it_tight


@pytest.mark.parametrize(
    "text, start, expected",
    [
        ("P...N", (0, 2), LEFT),  # left and right tie (up/down bump); left precedes right
        ("P\n.\n.\n.\nN", (2, 0), UP),  # up and down tie
        ("P..\n...", (1, 1), UP),  # up and left both lead to a cell next to the goal
        ("..P\n...", (1, 1), UP),  # up and right tie
        ("...\nP..", (0, 1), DOWN),  # down and left tie
        ("...\n..P", (0, 1), DOWN),  # down and right tie
    ],
)
def test_value_iteration_ties_go_to_the_first_action(text, start, expected):
    world = make_world(text, slip=0.0)
    reward = world.is_goal.astype(float)
    _, q, _ = value_iteration(world, reward)
    q = q_by_state(world, q)
    s = world.map.state(start)
    best = q[s].max()
    assert (np.abs(q[s] - best) < 1e-9).sum() == 2  # really a tie
    assert greedy_on(q)[s] == expected


@pytest.mark.parametrize(
    "row, expected",
    [
        ([1.0, 1.0, 0.0, 0.0], UP),
        ([0.0, 2.0, 2.0, 0.0], DOWN),
        ([0.0, 0.0, 3.0, 3.0], LEFT),
        ([-5.0, -4.0, -3.0, -2.0], RIGHT),
        ([0.0, 1.0 - 1e-12, 1.0, 0.0], DOWN),  # within TIE_TOLERANCE: tied
        ([0.0, 1.0 - 1e-6, 1.0, 0.0], LEFT),  # clearly smaller
        ([7.0, 7.0, 7.0, 7.0], UP),
    ],
)
def test_greedy_policy_on_hand_made_q(row, expected):
    q = np.array([row, row[::-1], [0.0, 0.0, 0.0, 1.0]])  # 3 states
    policy = greedy_on(q)
    assert policy.shape == (3,)
    assert policy[0] == expected and policy[2] == RIGHT
    assert policy[1] == 3 - max(i for i in range(4) if row[i] >= max(row) - 1e-10)


def test_value_iteration_equals_exact_policy_evaluation(default_world):
    w = default_world
    P = dense.dense_transitions(w.map, w.slip)
    rng = np.random.default_rng(7)
    for _ in range(3):
        reward = rng.normal(size=w.n_states)
        v, q_raw, _ = value_iteration(w, reward, discount=0.9, tolerance=1e-9)
        policy = greedy_policy(q_raw)
        q = q_by_state(w, q_raw)
        np.testing.assert_allclose(v, dense.policy_values(P, reward, policy, 0.9), atol=1e-8)
        np.testing.assert_allclose(q, reward[:, None] + 0.9 * P @ v, atol=1e-8)
        np.testing.assert_allclose(v, q.max(axis=1), atol=1e-8)


def test_transition_matrix_is_the_dense_p(default_world):
    w = default_world
    m = transition_matrix(w)
    assert m.shape == (w.n_states * 4, w.n_states)
    assert m.nnz <= 3 * w.n_states * 4
    P = dense.dense_transitions(w.map, w.slip)
    # rows s*A + a (state-major) or a*S + s (action-major), matching value_iteration's Q layout
    expected = P.transpose(1, 0, 2) if Q_IS_ACTION_MAJOR else P
    np.testing.assert_allclose(m.toarray(), expected.reshape(-1, w.n_states), atol=1e-15)


# --- MaxEnt IRL -----------------------------------------------------------------------------

# ..#P    states 0 1 - 2
# ....           3 4 5 6
# N...           7 8 9 10
TINY = "..#P\n....\nN..."


def tiny_world_and_demos():
    w = make_world(TINY)
    demos = [
        make_demo(w, [(1, 0), (1, 1), (1, 2), (1, 3), (0, 3)], "rrru"),
        make_demo(w, [(0, 0), (1, 0), (2, 0)], "rd"),  # slips down on 'right'
        make_demo(w, [(2, 2), (2, 3), (1, 3), (0, 3)], "ruu"),
        make_demo(w, [(0, 1), (1, 1), (2, 1), (2, 0)], "ddl"),
        make_demo(w, [(1, 2), (1, 2), (1, 3), (0, 3)], "urr"),  # bumps the wall above
    ]
    return w, demos


def driven_demos(world: GridWorld, starts, seed: int, goal: str = "nearer", max_moves: int = 300):
    """Demonstrations driven with the slip from `starts`, toward the nearer goal (or
    'preferred')."""
    rng = np.random.default_rng(seed)
    to_p = world.distances_to(world.map.preferred)
    to_n = world.distances_to(world.map.non_preferred)
    demos = []
    for s in starts:
        if goal == "preferred" or to_n[s] < 0 or (0 <= to_p[s] <= to_n[s]):
            distance = to_p
        else:
            distance = to_n
        demo = drive(world, int(s), distance, rng, max_moves)
        assert demo is not None
        demos.append(demo)
    return demos


def objective_for(world, demos, l2, smoothness, compiled=False):
    return MaxEntObjective(
        world, flatten_demonstrations(demos, world.n_states), l2, smoothness, compiled=compiled
    )


def test_flattened_demonstrations():
    w, demos = tiny_world_and_demos()
    steps = flatten_demonstrations(demos, w.n_states)
    assert steps.horizon == 4
    assert len(steps.t) == len(steps.s) == len(steps.a) == 4 + 2 + 3 + 3 + 3
    np.testing.assert_array_equal(steps.starts, np.bincount([3, 0, 9, 1, 5], minlength=11))
    np.testing.assert_array_equal(steps.visits, dense.demo_visits(demos, w.n_states))
    assert steps.visits[5] == 3 and steps.visits[2] == 3 and steps.visits[7] == 2


@pytest.mark.parametrize("l2, smoothness", [(0.3, 0.7), (0.1, 3.0)])
@pytest.mark.parametrize("compiled", [False, True])
def test_maxent_gradient_matches_finite_differences(l2, smoothness, compiled):
    w, demos = tiny_world_and_demos()
    objective = objective_for(w, demos, l2, smoothness, compiled)
    rng = np.random.default_rng(3)
    for _ in range(3):
        r = rng.normal(scale=1.5, size=w.n_states)
        _, g = objective(r)
        h = 1e-6
        fd = np.array(
            [
                (objective(r + h * e)[0] - objective(r - h * e)[0]) / (2 * h)
                for e in np.eye(w.n_states)
            ]
        )
        assert np.linalg.norm(fd - g) / np.linalg.norm(g) < 1e-5
        np.testing.assert_allclose(fd, g, rtol=1e-5, atol=1e-6)


def test_neighbour_pairs_are_the_adjacent_non_goal_pairs():
    for w in (make_world(TINY), GridWorld(load_map("default"))):
        fast = {tuple(sorted(p)) for p in neighbour_pairs(w).tolist()}
        assert len(fast) == len(neighbour_pairs(w))  # each pair once
        assert fast == {tuple(sorted(p)) for p in dense.adjacent_non_goal_pairs(w.map)}


@pytest.mark.parametrize("compiled", [False, True])
def test_maxent_objective_equals_dense_reference_on_the_tiny_map(compiled):
    w, demos = tiny_world_and_demos()
    P = dense.dense_transitions(w.map, w.slip)
    objective = objective_for(w, demos, 0.3, 0.7, compiled)
    rng = np.random.default_rng(11)
    for scale in (0.1, 1.0, 5.0):
        r = rng.normal(scale=scale, size=w.n_states)
        value, gradient = objective(r)
        ref_value, ref_gradient = dense.objective(P, w.map, demos, r, 0.3, 0.7)
        assert value == pytest.approx(ref_value, abs=1e-8, rel=1e-12)
        np.testing.assert_allclose(gradient, ref_gradient, rtol=0, atol=1e-8)
        values, policy = objective.soft_backward(r)
        ref_values, ref_policy = dense.soft_backward(P, r, dense.goal_mask(w.map), 4)
        np.testing.assert_allclose(values, ref_values, atol=1e-10)
        if policy.shape == (4, 4, w.n_states):  # (T, A, S) layout
            policy = policy.transpose(0, 2, 1)
        assert policy.shape == (4, w.n_states, 4)
        non_goal = ~w.is_goal
        np.testing.assert_allclose(policy[:, non_goal], ref_policy[:, non_goal], atol=1e-12)


@pytest.mark.parametrize("compiled", [False, True])
def test_maxent_objective_equals_dense_reference_on_the_default_map(default_world, compiled):
    w = default_world
    demos = driven_demos(w, w.start_states[::11], seed=5)
    P = dense.dense_transitions(w.map, w.slip)
    objective = objective_for(w, demos, 0.1, 3.0, compiled)
    rng = np.random.default_rng(12)
    for _ in range(2):
        r = rng.normal(size=w.n_states)
        value, gradient = objective(r)
        ref_value, ref_gradient = dense.objective(P, w.map, demos, r, 0.1, 3.0)
        assert value == pytest.approx(ref_value, abs=1e-8, rel=1e-12)
        np.testing.assert_allclose(gradient, ref_gradient, rtol=0, atol=1e-8)


def dense_optimum(w, demos, l2, smoothness):
    """The exact minimiser of the dense objective: tight L-BFGS, then Newton polishing."""
    P = dense.dense_transitions(w.map, w.slip)

    def f(r):
        return dense.objective(P, w.map, demos, r, l2, smoothness)

    result = optimize.minimize(
        f,
        np.zeros(w.n_states),
        jac=True,
        method="L-BFGS-B",
        options={"gtol": 1e-12, "ftol": 0.0, "maxiter": 10_000},
    )
    r = result.x
    for _ in range(4):
        h = 1e-5
        hessian = np.array([(f(r + h * e)[1] - f(r - h * e)[1]) / (2 * h) for e in np.eye(len(r))])
        r = r - np.linalg.solve((hessian + hessian.T) / 2, f(r)[1])
    assert np.abs(f(r)[1]).max() < 1e-12
    return r


@pytest.mark.parametrize("l2, smoothness", [(0.1, 3.0), (MaxEntIRL().l2, MaxEntIRL().smoothness)])
@pytest.mark.parametrize("precondition", [False, True])
@pytest.mark.parametrize("kernel", ["numpy", "compiled"])
def test_fit_reward_matches_the_dense_optimum(l2, smoothness, precondition, kernel):
    # Reference: scipy L-BFGS-B on the DENSE objective (gtol=1e-12, ftol=0), polished by Newton
    # steps to |gradient| < 1e-12. Fit: gradient_tolerance=1e-9, below what the objective's
    # rounding resolves (|f| ~ 1e2, so steps that gain less than ~1e-14 are invisible):
    # L-BFGS-B stops on that plateau, at a largest gradient component of 2e-10 to 4e-8 whose
    # exact place depends on the CPU's rounding of exp and log. Measured errors: 7.5e-9 at
    # (0.1, 3) and 1e-9 at (0.3, 10) on one CPU; up to 2.2e-8 on another (either kernel,
    # plain or preconditioned). Hence 5e-8, and the plateau's gradient below 1e-7.
    w, demos = tiny_world_and_demos()
    optimum = dense_optimum(w, demos, l2, smoothness)
    reward, _ = MaxEntIRL(
        l2=l2,
        smoothness=smoothness,
        gradient_tolerance=1e-9,
        precondition=precondition,
        kernel=kernel,
    ).fit_reward(w, demos)
    _, gradient = objective_for(w, demos, l2, smoothness)(reward)
    assert np.abs(gradient).max() < 1e-7
    assert np.abs(reward - optimum).max() <= 5e-8
    # strong convexity (Hessian >= l2 I) bounds the distance to the optimum by |gradient| / l2
    assert np.linalg.norm(reward - optimum) <= np.linalg.norm(gradient) / l2 + 1e-12
    # and the optimum of the dense objective is a stationary point of the fast one
    assert np.abs(objective_for(w, demos, l2, smoothness)(optimum)[1]).max() < 1e-10


def test_fit_reward_honours_gradient_tolerance(default_world):
    # The docstring: L-BFGS stops when the largest gradient component falls below
    # gradient_tolerance (or after max_iterations). A fit that reports success must meet it.
    # (scipy's L-BFGS-B on the same objective with ftol=0 meets 1e-6 here in 91 iterations.)
    w = default_world
    rng = np.random.default_rng(0)
    demos = driven_demos(w, rng.choice(w.start_states, 10, replace=False), seed=0)
    learner = MaxEntIRL(gradient_tolerance=1e-6)
    reward, result = learner.fit_reward(w, demos)
    _, gradient = objective_for(w, demos, learner.l2, learner.smoothness)(reward)
    assert result.success
    assert result.nit < 300
    assert np.abs(gradient).max() <= 1e-6


def test_prior_whitening_turns_the_prior_into_half_the_squared_norm(default_world):
    # u = R r with R^T R = l2 I + smoothness * Laplacian: u.u is the prior's quadratic form,
    # reward() inverts coordinates(), and gradient() is the adjoint of reward() (the chain rule).
    from lfdtui.learn.maxent import PriorWhitening

    w = default_world
    pairs = neighbour_pairs(w)
    whitening = PriorWhitening(w.n_states, pairs, 0.3, 10.0)
    rng = np.random.default_rng(4)
    r, du, g = rng.normal(size=(3, w.n_states))
    u = whitening.coordinates(r)
    diff = r[pairs[:, 0]] - r[pairs[:, 1]]
    assert u @ u == pytest.approx(0.3 * r @ r + 10.0 * diff @ diff, rel=1e-12)
    np.testing.assert_allclose(whitening.reward(u), r, rtol=0, atol=1e-12)
    assert whitening.gradient(g) @ du == pytest.approx(g @ whitening.reward(du), rel=1e-12)


def test_preconditioned_fit_reaches_the_plain_fits_optimum_in_fewer_iterations(default_world):
    w = default_world
    starts = np.random.default_rng(2).choice(w.start_states, 10, replace=False)
    demos = driven_demos(w, starts, seed=2)
    whitened, whitened_result = MaxEntIRL(gradient_tolerance=1e-6, precondition=True).fit_reward(
        w, demos
    )
    plain, plain_result = MaxEntIRL(gradient_tolerance=1e-6, precondition=False).fit_reward(
        w, demos
    )
    assert whitened_result.success and plain_result.success
    assert whitened_result.nit < plain_result.nit
    _, gradient = objective_for(w, demos, 0.3, 10.0, compiled=True)(whitened)  # auto: compiled
    assert np.abs(gradient).max() < 1e-6
    np.testing.assert_array_equal(whitened_result.jac, gradient)
    # both are within |gradient| / l2 of the one optimum (strong convexity)
    assert np.linalg.norm(whitened - plain) < 2 * 1e-6 * np.sqrt(w.n_states) / 0.3
    # warm-started at the optimum it stops before the first iteration
    again, result = MaxEntIRL(gradient_tolerance=1e-6, precondition=True).fit_reward(
        w, demos, initial_reward=whitened
    )
    assert result.nit == 0 and result.success and np.abs(again - whitened).max() < 1e-12


def test_maxent_fit_is_deterministic(default_world):
    w = default_world
    demos = driven_demos(w, w.start_states[::9], seed=1)
    first = MaxEntIRL().fit(w, demos)
    second = MaxEntIRL().fit(GridWorld(load_map("default"), slip=0.2), demos)
    assert np.array_equal(first.reward, second.reward)
    assert np.array_equal(first.policy, second.policy)
    assert first.iterations == second.iterations > 0


def test_maxent_needs_demonstrations(default_world):
    with pytest.raises(ValueError):
        MaxEntIRL().fit(default_world, [])
    with pytest.raises(ValueError):
        BehaviouralCloning().fit(default_world, [])


def test_learn_results_follow_the_protocol(default_world):
    w = default_world
    demos = driven_demos(w, w.start_states[::17], seed=2)
    for name in ("maxent", "bc"):
        result = make_learner(name).fit(w, demos)
        assert result.learner == name
        assert result.reward.shape == (w.n_states,) and result.policy.shape == (w.n_states,)
        assert set(np.unique(result.policy)) <= {0, 1, 2, 3}
        assert (result.policy[w.is_goal] == 0).all()
    with pytest.raises(ValueError):
        make_learner("dagger")


# --- behavioural cloning --------------------------------------------------------------------


# ....P    states  0  1  2  3  4(P)
# .....            5  6  7  8  9
# .....           10 11 12 13 14
def test_behavioural_cloning_by_hand():
    w = make_world("....P\n.....\n.....")
    demos = [
        make_demo(w, [(1, 0), (1, 1), (1, 2), (0, 2), (0, 3), (0, 4)], "ururr"),  # slip on 'up'
        make_demo(w, [(1, 1), (0, 1), (0, 2), (0, 3), (0, 4)], "urrr"),
        make_demo(w, [(1, 2), (1, 3), (0, 3), (0, 4)], "rur"),
        make_demo(w, [(1, 2), (1, 3), (1, 4), (0, 4)], "rru"),
    ]
    result = BehaviouralCloning().fit(w, demos)
    expected = {
        1: RIGHT,
        2: RIGHT,
        3: RIGHT,
        5: UP,
        6: UP,  # right once, up once: tie -> up (action order)
        7: RIGHT,  # up once, right twice
        8: UP,  # up once, right once: tie -> up
        9: UP,
        0: RIGHT,  # nearest demonstrated: 1 (right) and 5 (up), both at 1: lowest index 1
        10: UP,
        11: UP,
        12: RIGHT,
        13: UP,
        14: UP,  # the demonstrated cell above each
        4: UP,  # goal: 0
    }
    assert result.policy.tolist() == [expected[s] for s in range(15)]
    assert result.info["demonstrated_states"] == 8
    assert result.reward[4] == 1.0 and result.reward[3] == 0.75 and result.reward[14] == 0.0


def test_behavioural_cloning_nearest_is_manhattan_and_ignores_walls():
    # ......   states  0  1  2  3  4  5
    # .####.           6  -  -  -  -  7
    # ....P.           8  9 10 11 12 13     demonstrated: 11 'right', 13 'left'
    w = make_world("......\n.####.\n....P.")
    demos = [make_demo(w, [(2, 5), (2, 4)], "l"), make_demo(w, [(2, 3), (2, 4)], "r")]
    policy = BehaviouralCloning().fit(w, demos).policy
    s = w.map.state
    assert policy[s((2, 5))] == LEFT and policy[s((2, 3))] == RIGHT
    assert policy[s((0, 5))] == LEFT  # 2 from (2,5), 4 from (2,3)
    assert policy[s((2, 0))] == RIGHT  # 3 from (2,3), 5 from (2,5)
    assert policy[s((0, 3))] == RIGHT  # Manhattan 2 from (2,3), though 4 moves from (2,5) by path
    assert policy[s((0, 4))] == RIGHT  # 3 from both: the lower state index, 11 = (2,3)
    assert policy[s((1, 5))] == LEFT


# --- the learner actually learns -----------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_maxent_learns_from_demonstrations_that_cover_the_map(default_world, seed):
    w = default_world
    rng = np.random.default_rng(100 + seed)
    starts = rng.choice(w.start_states, 20, replace=False)
    demos = driven_demos(w, starts, seed=seed)
    terminals = {d.terminal for d in demos}
    assert terminals == set(w.map.goals)  # both goals were demonstrated
    result = MaxEntIRL().fit(w, demos)
    summary = summarise_rollouts(w, result.policy, terminals)
    assert summary.performance == 1.0
    assert summary.goal_reach_rate == 1.0


def right_side_demos(w: GridWorld, seed: int, n: int, columns_from: int):
    cols = w.map.cells[:, 1]
    pool = w.start_states[cols[w.start_states] >= columns_from]
    starts = np.random.default_rng(200 + seed).choice(pool, n, replace=False)
    return starts, driven_demos(w, starts, seed=seed, goal="preferred")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_sided_demonstrations_fail_on_the_other_side_of_the_default_map(default_world, seed):
    # The default map's corridors put N far along on the left; demonstrations from the right
    # (columns >= 6), all to P, leave the left side unsuccessful. Measured: performance
    # 0.63 / 0.59 / 0.66; unsuccessful starts' mean column 1.96 / 2.13 / 1.88.
    w = default_world
    starts, demos = right_side_demos(w, seed, n=10, columns_from=6)
    assert {d.terminal for d in demos} == set(w.map.preferred)
    result = MaxEntIRL().fit(w, demos)
    summary = summarise_rollouts(w, result.policy, set(w.map.preferred))
    assert summary.performance <= 0.9
    cols = w.map.cells[:, 1]
    unsuccessful = summary.starts[~summary.successful]
    assert cols[unsuccessful].mean() < cols[starts].min() - 3
    assert cols[unsuccessful].max() <= cols[starts].min()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_sided_demonstrations_fail_on_the_far_side_of_the_maze(seed):
    w = GridWorld(load_map("maze"), slip=0.2)
    starts, demos = right_side_demos(w, seed, n=10, columns_from=11)
    terminals = {d.terminal for d in demos}
    result = MaxEntIRL().fit(w, demos)
    summary = summarise_rollouts(w, result.policy, terminals)
    assert summary.performance <= 0.9
    cols = w.map.cells[:, 1]
    unsuccessful = summary.starts[~summary.successful]
    assert cols[unsuccessful].mean() < cols[starts].mean() - 5


# --- memory, warm starts and the bench's reference ------------------------------------------


@pytest.mark.parametrize("compiled", [False, True])
def test_checkpointed_objective_equals_the_dense_reference(default_world, compiled):
    # policy_memory=1 forces the smallest blocks (ceil(sqrt(T)) steps): every block but the
    # first is recomputed from its checkpointed values, and nothing may change.
    w = default_world
    demos = driven_demos(w, w.start_states[::11], seed=5)
    P = dense.dense_transitions(w.map, w.slip)
    steps = flatten_demonstrations(demos, w.n_states)
    lean = MaxEntObjective(w, steps, 0.1, 3.0, policy_memory=1, compiled=compiled)
    whole = MaxEntObjective(w, steps, 0.1, 3.0, compiled=compiled)
    assert lean.block == int(np.ceil(np.sqrt(steps.horizon))) < steps.horizon == whole.block
    assert lean._policy.nbytes < whole._policy.nbytes / 4
    r = np.random.default_rng(13).normal(size=w.n_states)
    value, gradient = lean(r)
    ref_value, ref_gradient = dense.objective(P, w.map, demos, r, 0.1, 3.0)
    assert value == pytest.approx(ref_value, abs=1e-8, rel=1e-12)
    np.testing.assert_allclose(gradient, ref_gradient, rtol=0, atol=1e-8)
    whole_value, whole_gradient = whole(r)
    assert value == whole_value
    np.testing.assert_allclose(gradient, whole_gradient, rtol=0, atol=1e-12)


def test_warm_start_reaches_the_same_optimum_in_fewer_iterations(default_world):
    w = default_world
    rng = np.random.default_rng(7)
    starts = rng.choice(w.start_states, 10, replace=False)
    first, more = driven_demos(w, starts[:5], seed=7), driven_demos(w, starts[5:], seed=8)
    learner = MaxEntIRL(gradient_tolerance=1e-6)
    previous, _ = learner.fit_reward(w, first)
    cold, cold_result = learner.fit_reward(w, first + more)
    warm, warm_result = learner.fit_reward(w, first + more, initial_reward=previous)
    assert cold_result.success and warm_result.success
    assert warm_result.nit < cold_result.nit
    # strong convexity: both are within |gradient| / l2 of the one optimum
    assert np.abs(warm - cold).max() < 2 * 1e-6 * np.sqrt(w.n_states) / learner.l2
    again, result = learner.fit_reward(w, first + more, initial_reward=cold)
    assert result.nit <= 1 and np.abs(again - cold).max() < 1e-9
    fitted = MaxEntIRL().fit(w, first + more, initial_reward=previous)
    assert fitted.info["warm_start"] is True
    assert MaxEntIRL().fit(w, first).info["warm_start"] is False
    with pytest.raises(ValueError, match="initial_reward"):
        learner.fit_reward(w, first, initial_reward=np.zeros(3))


def test_bench_reference_gradient_is_the_objectives(default_world):
    from lfdtui.learn.reference import ReferenceMaxEnt, reference_gradient

    w = default_world
    demos = driven_demos(w, w.start_states[::13], seed=3)
    steps = flatten_demonstrations(demos, w.n_states)
    objective = MaxEntObjective(w, steps, 0.1, 0.0)
    r = np.random.default_rng(5).normal(size=w.n_states)
    expected = reference_gradient(
        objective.matrix, r, objective.goals, steps.starts, steps.visits, steps.horizon, 0.1
    )
    np.testing.assert_allclose(expected, objective(r)[1], rtol=0, atol=1e-10)
    result = ReferenceMaxEnt(iterations=5).fit(w, demos)
    assert result.iterations == 5 and result.policy.shape == (w.n_states,)


def test_the_learner_registry_says_what_each_learner_class_takes():
    """The registry is plain data; it must agree with the classes it names (the
    engine passes the discount and a warm start by it, no longer by inspecting them)."""
    import inspect

    from lfdtui.learn import LEARNER_NAMES, LEARNER_SPECS, LEARNERS, LearnerName

    assert LEARNER_NAMES == ("maxent", "bc") == tuple(LEARNER_SPECS) == tuple(LearnerName)
    assert set(LEARNERS) == set(LEARNER_SPECS)
    for name, spec in LEARNER_SPECS.items():
        takes = inspect.signature(LEARNERS[name]).parameters
        assert set(spec.settings) <= set(takes), name
        assert spec.plans_with_discount == ("discount" in takes), name
        assert "initial_reward" in inspect.signature(LEARNERS[name].fit).parameters, name
    # every learner takes the engine's warm start; the one whose spec says so starts from it
    world, demos = tiny_world_and_demos()
    for name, spec in LEARNER_SPECS.items():
        learner = make_learner(name)
        cold = learner.fit(world, demos)
        warm = learner.fit(world, demos, initial_reward=cold.reward)
        assert warm.info.get("warm_start", False) == spec.warm_starts, name
        if not spec.warm_starts:  # ignored: the same fit
            assert (warm.reward == cold.reward).all() and (warm.policy == cold.policy).all()
    assert LEARNER_SPECS["maxent"].plans_with_discount
    assert not LEARNER_SPECS["bc"].plans_with_discount


def test_kernel_auto_resolves_by_map_size_and_both_kernels_agree_on_a_large_map():
    from lfdtui.learn.maxent import COMPILED_MAX_STATES, resolve_kernel
    from lfdtui.sim.bench_scenario import bench_demonstrations, open_grid

    assert resolve_kernel("auto", COMPILED_MAX_STATES) == "compiled"
    assert resolve_kernel("auto", COMPILED_MAX_STATES + 1) == "numpy"
    assert resolve_kernel("numpy", 10) == "numpy"
    assert resolve_kernel("compiled", 10**6) == "compiled"
    with pytest.raises(ValueError, match="unknown MaxEnt kernel 'fast'"):
        MaxEntIRL(kernel="fast")
    w = GridWorld(open_grid(40))
    demos = bench_demonstrations(w, 8, np.random.default_rng(3))
    r = np.random.default_rng(4).normal(size=w.n_states)
    steps = flatten_demonstrations(demos, w.n_states)
    for memory in (1, 8 * 2**20):  # checkpointed blocks, and the whole horizon at once
        v_numpy, g_numpy = MaxEntObjective(w, steps, 0.3, 10.0, policy_memory=memory)(r)
        v_comp, g_comp = MaxEntObjective(w, steps, 0.3, 10.0, policy_memory=memory, compiled=True)(
            r
        )
        assert v_comp == pytest.approx(v_numpy, rel=1e-13)
        np.testing.assert_allclose(g_comp, g_numpy, rtol=0, atol=1e-11)


def test_the_fit_logs_the_kernel_it_used_and_whether_it_preconditioned(default_world):
    demos = driven_demos(default_world, default_world.start_states[::9], seed=1)
    settings = MaxEntIRL().fit(default_world, demos).info["settings"]
    assert settings["kernel"] == "compiled" and settings["precondition"] is True
    fitted = MaxEntIRL(kernel="numpy", precondition=False).fit(default_world, demos)
    settings = fitted.info["settings"]
    assert settings["kernel"] == "numpy" and settings["precondition"] is False
    assert MaxEntIRL(preset="paper").settings(10)["kernel"] == "compiled"


@pytest.mark.parametrize("discount", [0.5, 0.9, 0.99])
def test_compiled_value_iteration_is_the_numpy_one_bit_for_bit(default_world, discount):
    # the same sums in the same order: values, Q and iteration count identical
    for seed in range(3):
        reward = np.random.default_rng(seed).normal(size=default_world.n_states)
        plain = value_iteration(default_world, reward, discount)
        compiled = value_iteration(default_world, reward, discount, compiled=True)
        assert plain[2] == compiled[2] > 1
        assert np.array_equal(plain[0], compiled[0]) and np.array_equal(plain[1], compiled[1])
    capped = value_iteration(default_world, reward, discount, max_iterations=3, compiled=True)
    assert capped[2] == 3 == value_iteration(default_world, reward, discount, max_iterations=3)[2]
