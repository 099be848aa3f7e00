"""Before any rclpy context: DDS on loopback and a ROS domain of this test run's own."""

import pytest

from bi3d_ros.dds import apply_isolated_run_defaults

apply_isolated_run_defaults()


@pytest.fixture(scope="session")
def hold_still_checkpoint(tmp_path_factory):
    """The tiny hold-still policy of ``stack.train_hold_still_policy``, trained once per
    session for every test that runs the whole stack (20-90 s on 2 shared cores)."""
    from .stack import train_hold_still_policy

    return train_hold_still_policy(tmp_path_factory.mktemp("policy") / "hold.pt")
