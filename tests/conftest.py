"""Plans shared by the test modules (solved once per session)."""

import pytest

import domains.bottle as bottle
import lgp_force


@pytest.fixture(scope="session")
def two_arm_plan():
    return lgp_force.solve(bottle.problem("fixturing", seed=0), seed=0)


@pytest.fixture(scope="session")
def one_arm_plan():
    return lgp_force.solve(bottle.problem("fixturing", without=("second_arm",), seed=1), seed=1)


@pytest.fixture(scope="session")
def vise_plan():
    return lgp_force.solve(bottle.problem("fixturing", without=("second_arm", "mats"), seed=2),
                           seed=2)


@pytest.fixture(scope="session")
def push_twist_plans():
    # one arm, as the paper's strategy table (with two arms every strategy also appears
    # with a holding second arm, which multiplies the enumeration)
    return lgp_force.enumerate_strategies(
        bottle.problem("push-twist", without=("second_arm",), seed=0), max_depth=2)
