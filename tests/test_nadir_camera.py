"""The gimbal-stabilised nadir camera of assets/quadrotor.xml: it follows the UAV's position
but looks straight down whatever the attitude, unlike the body-fixed ``down`` camera."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from maup_mj.params import PAPER_POWER
from maup_mj.swarm_model import build_swarm
from maup_mj.vehicle import BODY_CAMERA_NAME, CAMERA_NAME, QUADROTOR_XML


def _camera_axes(data: mujoco.MjData, camera: int) -> tuple[np.ndarray, np.ndarray]:
    """(viewing direction, image up) of a camera in the world frame."""
    rotation = data.cam_xmat[camera].reshape(3, 3)
    return -rotation[:, 2], rotation[:, 1]


def test_nadir_is_the_default_and_stays_nadir_when_the_uav_tilts() -> None:
    assert CAMERA_NAME == "nadir" and BODY_CAMERA_NAME == "down"
    swarm = build_swarm(1, 2, PAPER_POWER, camera_fovy_deg=50.0)
    model, data = swarm.model, mujoco.MjData(swarm.model)
    nadir = int(swarm.camera_ids[0, 1])
    assert model.camera(nadir).name == "drone_1/nadir"
    body_fixed = model.camera("drone_1/down").id
    assert model.cam_fovy[nadir] == model.cam_fovy[body_fixed] == 50.0

    qpos = swarm.qpos_index[0, 1]
    tilt = np.radians(30.0)  # 30 deg pitch, as when accelerating hard
    data.qpos[qpos[:3]] = [120.0, 80.0, 50.0]
    data.qpos[qpos[3:]] = [np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)

    look, up = _camera_axes(data, nadir)
    np.testing.assert_allclose(look, [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(up, [1.0, 0.0, 0.0], atol=1e-12)  # image up = world +x
    np.testing.assert_allclose(data.cam_xpos[nadir], [120.0, 80.0, 50.0 - 0.04], atol=1e-9)

    look_body, _ = _camera_axes(data, body_fixed)
    angle = np.degrees(np.arccos(np.clip(-look_body[2], -1.0, 1.0)))
    assert angle == pytest.approx(30.0, abs=1e-9)  # the body-fixed camera looks sideways


def test_both_cameras_are_in_the_standalone_model() -> None:
    model = mujoco.MjModel.from_xml_path(str(QUADROTOR_XML))
    nadir, down = model.camera(CAMERA_NAME), model.camera(BODY_CAMERA_NAME)
    assert nadir.mode[0] == mujoco.mjtCamLight.mjCAMLIGHT_TRACK
    assert down.mode[0] == mujoco.mjtCamLight.mjCAMLIGHT_FIXED
    np.testing.assert_array_equal(nadir.pos, down.pos)
    np.testing.assert_array_equal(nadir.quat, down.quat)
    assert nadir.fovy[0] == down.fovy[0] == 40.0
