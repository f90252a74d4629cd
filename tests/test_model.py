"""The lumped model: parameters, matrices, controllability (paper section 3)."""

import math

import numpy as np
import pytest

from wormtrack.errors import InputError
from wormtrack.model import (
    ACTUATOR_AREA_M2,
    RobotParams,
    controllability,
    discretize_zoh,
    friction_force,
    state_matrices,
)


def test_defaults_are_the_papers_values():
    p = RobotParams()
    assert (p.m1, p.m2, p.k, p.c, p.vs, p.ts) == (0.2, 0.2, 200.0, 1.3, 0.001, 0.001)
    mu_s, mu_k = p.friction_table()
    np.testing.assert_allclose(mu_s, [[0.13, 1.0], [0.13, 1.0]])
    np.testing.assert_allclose(mu_k, [[0.0975, 0.75], [0.0975, 0.75]])  # eq. (14)
    # eq. (1): 0.7 kPa -> 0.66 N and 20.7 kPa -> 19.9 N
    assert 0.7e3 * ACTUATOR_AREA_M2 == pytest.approx(0.66, abs=0.02)
    assert 20.7e3 * ACTUATOR_AREA_M2 == pytest.approx(19.9, abs=0.05)


def test_front_anchor_override_and_explicit_kinetic():
    p = RobotParams(front_mu_s_high=0.8, mu_k_low=0.05)
    mu_s, mu_k = p.friction_table()
    assert mu_s[1, 1] == 0.8 and mu_s[0, 1] == 1.0
    assert mu_k[1, 1] == pytest.approx(0.6)
    assert mu_k[0, 0] == mu_k[1, 0] == 0.05


@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"m1": -0.2}, "`m1` must be positive"),
        ({"mu_k_high": 1.2}, "kinetic friction must not exceed static"),
        ({"ts": 0.0}, "`ts` must be positive"),
        ({"k": float("nan")}, "finite"),
        ({"incline_deg": 95.0}, "incline_deg"),
    ],
)
def test_invalid_parameters_raise_a_clear_error(changes, fragment):
    with pytest.raises(InputError, match=fragment):
        RobotParams(**changes)


def test_all_problems_are_reported_at_once():
    with pytest.raises(ValueError) as info:  # InputError is a ValueError
        RobotParams(m1=-1, m2=0, ts=-1)
    message = str(info.value)
    assert "m1" in message and "m2" in message and "ts" in message


def test_state_matrices_match_eq_2_and_9():
    p = RobotParams(m1=0.3, m2=0.1, k=150.0, c=2.0)
    a, b0, b1 = state_matrices(p)
    assert a[2].tolist() == pytest.approx([-500.0, 500.0, -2.0 / 0.3, 2.0 / 0.3])
    assert a[3].tolist() == pytest.approx([1500.0, -1500.0, 20.0, -20.0])
    assert b0.ravel().tolist() == pytest.approx([0, 0, -1 / 0.3, 10.0])
    assert b1[2].tolist() == pytest.approx([-1 / 0.3, 1 / 0.3, 0])
    assert b1[3].tolist() == pytest.approx([10.0, 0, 10.0])


def test_zoh_matches_scipy_cont2discrete():
    from scipy.signal import cont2discrete

    a, _, b1 = state_matrices(RobotParams(k=300.0, c=0.7))
    ad, bd = discretize_zoh(a, b1, 1e-3)
    ref_ad, ref_bd, *_ = cont2discrete((a, b1, np.eye(4), np.zeros((4, 3))), 1e-3, method="zoh")
    np.testing.assert_allclose(ad, ref_ad, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(bd, ref_bd, rtol=1e-10, atol=1e-14)


def test_controllability_ranks_and_reachable_subspace():
    for params in (RobotParams(), RobotParams(m1=0.3, m2=0.1, k=80.0, c=0.5)):
        result = controllability(params)
        assert result.rank_frictionless == 2
        assert result.rank_with_friction == 4
        basis = result.reachable_basis
        # eq. (4): every reachable state leaves the centre of mass (and its momentum) alone
        np.testing.assert_allclose(np.array([params.m1, params.m2, 0, 0]) @ basis, 0.0, atol=1e-12)
        np.testing.assert_allclose(np.array([0, 0, params.m1, params.m2]) @ basis, 0.0, atol=1e-12)


def test_friction_block_cases_of_eq_5():
    normal, vs = 0.2 * 9.81, 1e-3
    # sliding: kinetic friction against the velocity
    assert friction_force(0.01, 5.0, 1.0, 0.75, normal, vs) == (pytest.approx(-0.75 * normal), False)
    # inside the band and below the static limit: friction cancels the net force
    assert friction_force(0.0, 1.5, 1.0, 0.75, normal, vs) == (-1.5, True)
    # breaking away: kinetic friction against the applied force
    force, stuck = friction_force(0.0, -3.0, 1.0, 0.75, normal, vs)
    assert force == pytest.approx(0.75 * normal) and not stuck
    force, _ = friction_force(-5e-4, 3.0, 1.0, 0.75, normal, vs, breakaway="oppose_velocity")
    assert force == pytest.approx(0.75 * normal)
    assert math.isclose(friction_force(0.0, 0.0, 0.0, 0.0, normal, vs)[0], 0.0)


def test_expm_matches_scipy_on_plants_and_rough_matrices(rng):
    import scipy.linalg

    from wormtrack.model import _expm

    for params in (RobotParams(), RobotParams(k=2000.0, c=10.0, m1=0.05), RobotParams(k=1.0, c=0.0)):
        a, _, b1 = state_matrices(params)
        block = np.zeros((7, 7))
        block[:4, :4], block[:4, 4:] = a, b1
        for ts in (1e-4, 1e-3, 1e-2):
            np.testing.assert_allclose(_expm(block * ts), scipy.linalg.expm(block * ts), rtol=1e-11, atol=1e-14)
    m = rng.normal(size=(5, 5)) * 2
    np.testing.assert_allclose(_expm(m), scipy.linalg.expm(m), rtol=1e-10)
