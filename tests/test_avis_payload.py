"""avis_like's payload parameters (issue 15): neutral defaults, and each one's physics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import eigh

from frfdecouple.examples import avis_like


def test_neutral_values_reproduce_the_default_plant_bit_for_bit() -> None:
    a = avis_like(seed=2, n_freq=300)
    b = avis_like(seed=2, n_freq=300, mass=600.0, inertia_scale=(1.0, 1.0, 1.0),
                  cog_shift=(0.0, 0.0, 0.0), stiffness_scale=np.ones((2, 4)))
    assert np.array_equal(a.frf.H, b.frf.H) and np.array_equal(a.H_true, b.H_true)
    for name in ("M", "D", "K", "B", "C", "inertia", "module_points"):
        assert np.array_equal(getattr(a.params, name), getattr(b.params, name)), name


def test_cog_shift_moves_the_true_centre_of_gravity_only() -> None:
    a = avis_like(seed=1, n_freq=50, snr_db=np.inf)
    b = avis_like(seed=1, n_freq=50, snr_db=np.inf, cog_shift=(0.05, -0.02, 0.01))
    np.testing.assert_allclose(b.params.cog_offset - a.params.cog_offset, [0.05, -0.02, 0.01],
                               atol=1e-15)
    np.testing.assert_allclose(a.params.module_points - b.params.module_points,
                               np.tile([0.05, -0.02, 0.01], (4, 1)), atol=1e-15)
    # the kinematic decoupling keeps the nominal geometry
    assert np.array_equal(a.Ty_kinematic, b.Ty_kinematic)
    assert np.array_equal(a.Tu_kinematic, b.Tu_kinematic)
    assert not np.allclose(a.H_true, b.H_true)


def test_stiffness_scale_per_module() -> None:
    a = avis_like(seed=0, n_freq=50)
    b = avis_like(seed=0, n_freq=50, stiffness_scale=[[2.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 0.5]])
    np.testing.assert_allclose(b.params.k_vertical / a.params.k_vertical, [2, 1, 1, 1])
    np.testing.assert_allclose(b.params.k_horizontal / a.params.k_horizontal, [1, 1, 1, 0.5])
    # damping follows the stiffness: same damping ratio, c proportional to sqrt(k)
    np.testing.assert_allclose(b.params.c_vertical / a.params.c_vertical,
                               np.sqrt([2, 1, 1, 1]))
    c = avis_like(seed=0, n_freq=50, stiffness_scale=4.0)
    np.testing.assert_allclose(np.sort(c.params.rigid_freq), 2 * np.sort(a.params.rigid_freq),
                               rtol=1e-10)  # uniform stiffness x4: every suspension mode x2


def test_mass_and_inertia_distribution() -> None:
    a = avis_like(seed=0, n_freq=50)
    b = avis_like(seed=0, n_freq=50, mass=900.0, inertia_scale=(1.0, 1.0, 2.0))
    assert b.params.mass == 900.0 and b.params.M[0, 0] == 900.0
    ja = np.sort(eigh(a.params.inertia, eigvals_only=True))
    jb = np.sort(eigh(b.params.inertia, eigvals_only=True))
    np.testing.assert_allclose(jb, ja * 1.5 * np.array([1, 1, 2]), rtol=1e-12)


def test_noise_seed_changes_the_noise_only() -> None:
    a = avis_like(seed=0, n_freq=80)
    b = avis_like(seed=0, n_freq=80, noise_seed=7)
    assert np.array_equal(a.H_true, b.H_true) and not np.array_equal(a.frf.H, b.frf.H)
    assert np.array_equal(b.frf.H, avis_like(seed=0, n_freq=80, noise_seed=7).frf.H)


@pytest.mark.parametrize("kwargs, message", [
    ({"mass": 0.0}, "mass must be > 0"),
    ({"inertia_scale": (1.0, 0.0, 1.0)}, r"inertia_scale must be \(3,\) finite positive"),
    ({"cog_shift": (0.0, 1.0)}, "cog_shift must be three finite numbers"),
    ({"stiffness_scale": [1.0, 2.0]}, r"stiffness_scale must be \(2, 4\) finite positive"),
    ({"stiffness_scale": -1.0}, r"stiffness_scale must be \(2, 4\) finite positive"),
    ({"noise_seed": -1}, "noise_seed must be >= 0"),
])
def test_payload_parameter_errors(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        avis_like(n_freq=10, **kwargs)
