"""Brown-Conrady projection and deprojection against hand-computed values (librealsense semantics)."""

import numpy as np
import pytest

from dronevla_cli.cameras.distortion import DistortionError, deproject_pixel, project_point
from dronevla_cli.perception.localize import deproject, project
from dronevla_cli.types import CameraIntrinsics

# A D435 colour stream at 640x480 has fx, fy about 615 px.
COEFFS = (0.1, -0.05, 0.001, -0.002, 0.01)  # k1, k2, p1, p2, k3
BC = CameraIntrinsics(640, 480, 615.0, 615.0, 320.0, 240.0, "brown_conrady", COEFFS)

# By hand, for the undistorted normalised point (0.3, -0.2): r2 = 0.13,
# f = 1 + 0.1 r2 - 0.05 r2^2 + 0.01 r2^3 = 1.01217697,
# x_d = 0.3 f + 2 p1 (0.3)(-0.2) + p2 (r2 + 2 * 0.09) = 0.303653091 - 0.00012 - 0.00062 = 0.302913091,
# y_d = -0.2 f + 2 p2 (0.3)(-0.2) + p1 (r2 + 2 * 0.04) = -0.202435394 + 0.00024 + 0.00021 = -0.201985394,
# u = 615 x_d + 320 = 506.291551, v = 615 y_d + 240 = 115.778983.
UV_HAND = (506.291551, 115.778983)


def test_brown_conrady_projection_matches_the_hand_computed_pixel():
    uv = project_point([0.6, -0.4, 2.0], BC)
    assert uv == pytest.approx(UV_HAND, abs=1e-5)


def test_brown_conrady_deprojection_undoes_the_hand_computed_distortion():
    p = deproject_pixel(UV_HAND, 2.0, BC)
    # 10 fixed-point iterations converge far below a micrometre for coefficients this size.
    assert p == pytest.approx([0.6, -0.4, 2.0], abs=2e-6)


def test_inverse_brown_conrady_radial_only_solves_the_cubic():
    # k1 only: x (1 + k1 x^2) = x0 with x0 = (443 - 320) / 615 = 0.2; the real root of
    # 0.1 x^3 + x - 0.2 = 0 is x = 0.19920945 (np.roots, or three fixed-point steps by hand:
    # 0.2 / 1.004 = 0.199203, 0.2 / 1.0039683 = 0.199209, ...).
    k = CameraIntrinsics(640, 480, 615.0, 615.0, 320.0, 240.0, "inverse_brown_conrady", (0.1, 0, 0, 0, 0))
    p = deproject_pixel((443.0, 240.0), 1.5, k)
    assert p == pytest.approx([0.19920945 * 1.5, 0.0, 1.5], abs=1e-7)


def test_round_trip_over_the_image_and_the_principal_point_is_fixed():
    u, v = np.meshgrid(np.linspace(0, 639, 9), np.linspace(0, 479, 7))
    uv = np.stack([u, v], axis=-1)
    for model in ("brown_conrady", "inverse_brown_conrady"):
        k = CameraIntrinsics(640, 480, 615.0, 615.0, 321.5, 238.25, model, (0.05, -0.02, 0.0005, 0.0008, 0.0))
        p = deproject_pixel(uv, 3.0, k)
        assert np.all(p[..., 2] == 3.0)
        assert project_point(p, k) == pytest.approx(uv, abs=1e-4)
        assert deproject_pixel((321.5, 238.25), 2.0, k) == pytest.approx([0.0, 0.0, 2.0], abs=1e-12)
    # k1 > 0 (pincushion) pushes the image outwards: the corner's true ray lies inside the pinhole ray.
    corner = deproject_pixel((0.0, 0.0), 1.0, BC)
    assert (0.0 - 320.0) / 615.0 < corner[0] < 0.0 and (0.0 - 240.0) / 615.0 < corner[1] < 0.0


def test_localisation_uses_the_lens_model_of_the_frame():
    p = deproject(UV_HAND[0], UV_HAND[1], 2.0, BC)
    assert p == pytest.approx([0.6, -0.4, 2.0], abs=2e-6)
    assert project(p, BC) == pytest.approx(UV_HAND, abs=1e-5)
    pinhole = CameraIntrinsics(640, 480, 615.0, 615.0, 320.0, 240.0)
    assert deproject(UV_HAND[0], UV_HAND[1], 2.0, pinhole)[0] == pytest.approx(2.0 * 186.291551 / 615.0)


def test_models_librealsense_refuses_are_refused():
    forward = CameraIntrinsics(640, 480, 615.0, 615.0, 320.0, 240.0, "modified_brown_conrady", COEFFS)
    with pytest.raises(DistortionError, match="cannot be deprojected"):
        deproject_pixel((100.0, 100.0), 1.0, forward)
    with pytest.raises(DistortionError, match="unknown distortion model 'fisheye'"):
        project_point([0.0, 0.0, 1.0], CameraIntrinsics(64, 48, 50.0, 50.0, 32.0, 24.0, "fisheye"))
