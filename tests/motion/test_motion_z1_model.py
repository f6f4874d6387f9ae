"""The Z1 URDF is the one source of the arm's numbers: it loads everywhere and parses strictly."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from drivers import z1_model


def test_urdf_loads_in_mujoco_with_the_same_limits() -> None:
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_path(str(z1_model.urdf_path()))
    names = [model.joint(i).name for i in range(model.njnt)]
    assert names == [*z1_model.ARM_JOINTS, z1_model.GRIPPER_JOINT]
    np.testing.assert_allclose(model.jnt_range[:6, 0], z1_model.ARM_LOWER)
    np.testing.assert_allclose(model.jnt_range[:6, 1], z1_model.ARM_UPPER)
    assert model.body("gripper_tcp") is not None  # fixed frames survive (fusestatic off)
    assert model.body("link02").mass[0] == pytest.approx(1.1913)


def test_urdf_loads_in_pinocchio_with_masses_and_tcp() -> None:
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(z1_model.urdf_path()))
    assert model.nq == 7 and model.existFrame(z1_model.TCP_FRAME)
    np.testing.assert_allclose(model.velocityLimit, 3.1415)
    masses = [model.inertias[i].mass for i in range(1, model.njoints)]
    np.testing.assert_allclose(masses[:6], [0.6733, 1.1913, 0.8394, 0.5640, 0.3894, 0.2888 + 0.5260])


def test_malformed_urdf_names_the_file_and_joint(tmp_path: pathlib.Path) -> None:
    text = z1_model.urdf_path().read_text()
    broken = tmp_path / "z1.urdf"
    broken.write_text(text.replace('effort="60"', 'effort="sixty"'))
    with pytest.raises(z1_model.Z1ModelError, match=r"z1\.urdf: joint 'joint2' <limit>"):
        z1_model.read_joint_limits(broken)
    missing = tmp_path / "missing.urdf"
    with pytest.raises(z1_model.Z1ModelError, match="missing.urdf: cannot read"):
        z1_model.read_joint_limits(missing)


def test_limit_helpers() -> None:
    q = np.array([9.0, -1.0, 1.0, 0.0, 0.0, 0.0])
    clamped = z1_model.clamp_arm(q)
    assert z1_model.within_arm_limits(clamped) and not z1_model.within_arm_limits(q)
    assert not z1_model.within_arm_limits(np.zeros(5))
