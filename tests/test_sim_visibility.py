"""Track-point visibility in the simulator: exact ray casts, hand-built geometry."""

from __future__ import annotations

import numpy as np

from dynopets.sim.bodies import Body
from dynopets.sim.frames import _visible
from dynopets.sim.meshes import box
from dynopets.sim.render import Renderer

K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])


def _scene() -> Renderer:
    """A 10 mm thick plate (object, id 0) facing the camera at 0.87 m, and a small cube (id 1) in front of
    its left half; camera at the world origin looking along +z."""
    plate = Body.from_mesh("plate", box((0.2, 0.2, 0.010), center=(0, 0, 0.875), cell=0.02))
    cube = Body.from_mesh("cube", box((0.03, 0.03, 0.03), center=(-0.05, 0, 0.6), cell=0.01))
    r = Renderer([plate, cube], {0: np.eye(4), 1: np.eye(4)}, 0.3, 0.6, 0.2, (0, 0, -1), nthreads=1)
    r.set_poses({})
    return r


def _uv(pc: np.ndarray) -> np.ndarray:
    return (pc[:, :2] / pc[:, 2:3]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]


def test_front_face_visible_back_face_and_occluded_points_hidden():
    r = _scene()
    front = np.array([[0.03, 0.02, 0.870], [0.05, -0.04, 0.870]])  # on the face towards the camera
    back = np.array([[0.03, 0.02, 0.880], [0.05, -0.04, 0.880]])  # 10 mm behind it: the old test (12.7 mm) saw them
    behind_cube = np.array([[-0.05 * 0.870 / 0.6, 0.0, 0.870]])  # on the front face, on the ray through the cube
    pc = np.vstack([front, back, behind_cube])
    vis = _visible(r, np.eye(4), pc, _uv(pc), (640, 480), 0, 0.001)
    np.testing.assert_array_equal(vis, [True, True, False, False, False])


def test_outside_the_image_and_behind_the_camera_hidden():
    r = _scene()
    pc = np.array([[0.09, 0.0, 0.870], [0.0, 0.0, 0.870], [0.0, 0.0, -0.5]])
    uv = _uv(pc)
    uv[0] = [640.2, 240.0]  # projects just right of the last column
    vis = _visible(r, np.eye(4), pc, uv, (640, 480), 0, 0.001)
    np.testing.assert_array_equal(vis, [False, True, False])


def test_first_hit_depth_matches_the_geometry():
    r = _scene()
    pc = np.array([[0.02, 0.01, 0.5], [-0.05, 0.0, 0.5]])
    z, gid = r.first_hit(pc, np.eye(4))
    np.testing.assert_allclose(z, [0.870, 0.585], atol=1e-5)
    np.testing.assert_array_equal(gid, [0, 1])
