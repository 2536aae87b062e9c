"""Every public function refuses bad input with a ValueError that names the argument."""

import numpy as np
import pytest

from prt import envmap, relight, sh


@pytest.mark.parametrize("call, name", [
    (lambda: relight.radiance(np.ones((2, 4)), np.array(["a"] * 4)), "light"),
    (lambda: relight.radiance(np.ones((2, 4)), np.ones(4), out=[0, 0]), "out"),
    (lambda: relight.radiance(np.ones((2, 4)), np.full(4, np.nan)), "light"),
    (lambda: relight.light_in_local_frame(1.0, np.eye(3)), "light_world"),
    (lambda: envmap.reconstruct_equirect(np.ones(4), None, 4), "width"),
    (lambda: envmap.reconstruct_equirect(np.ones(4), True, 4), "width"),
    (lambda: envmap.reconstruct_equirect(np.ones(5), 8, 4), "coeffs"),
    (lambda: envmap.uv_to_direction([np.nan], [0.5]), "u and v"),
    (lambda: envmap.row_solid_angles(0, 8), "height"),
    (lambda: sh.rotation_z(None, 3), "angle"),
    (lambda: sh.index(True, 0), "l and m"),
    (lambda: sh.order_of(5), "coeffs"),
    (lambda: sh.rotate_zyz(np.ones((2, 4)), 0.0, np.nan, 0.0), "beta"),
])
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(ValueError, match=name):
        call()
