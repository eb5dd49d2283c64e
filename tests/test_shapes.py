import jax.numpy as jnp
import numpy as np
import pytest

from mjx_strike.core.shapes import ShapeKind, bounding_radius


def test_bounding_radius_is_the_half_diagonal_of_a_box_and_the_radius_of_a_cylinder():
    assert bounding_radius(ShapeKind.BOX, (0.06, 0.08, 0.03)) == pytest.approx(0.05)
    assert bounding_radius(ShapeKind.CYLINDER, (0.025, 0.025, 0.04)) == 0.025
    kinds = jnp.asarray([ShapeKind.BOX, ShapeKind.CYLINDER])
    sizes = jnp.asarray([[0.06, 0.08, 0.03], [0.025, 0.025, 0.04]])
    np.testing.assert_allclose(np.asarray(bounding_radius(kinds, sizes)), [0.05, 0.025], rtol=1e-6)
