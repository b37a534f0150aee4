"""The compiled single-branch IK agrees with the numpy IK on every branch."""

from __future__ import annotations

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.robot.ik_compiled import ik_branch_compiled


@pytest.mark.parametrize("branch", range(8))
def test_matches_numpy_ik(branch: int) -> None:
    q = np.random.default_rng(branch).uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, size=(2000, 6))
    poses = rb.fk(q)
    qa, oka = rb.ik_branch(poses, branch)
    qb, okb = ik_branch_compiled(poses, branch)
    assert np.array_equal(oka, okb)
    assert np.allclose(qa[oka], qb[okb], atol=1e-10)
    assert np.allclose(rb.fk(qb[okb]), poses[okb], atol=1e-9)
    assert 0.05 < okb.mean() < 1.0


def test_unreachable_is_nan_and_bad_branch() -> None:
    far = np.eye(4)
    far[:3, 3] = [5.0, 0.0, 0.0]
    q, ok = ik_branch_compiled(far[None], 0)
    assert not ok[0] and np.isnan(q[0]).all()
    with pytest.raises(ValueError):
        ik_branch_compiled(far[None], 8)
