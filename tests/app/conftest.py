import pytest

from tests.app.devices.hardware_setup import make_hardware_recording


@pytest.fixture(scope="session")
def hardware_recording(tmp_path_factory):
    """A RealSense recording of the simulated robot seen by a 640x360 camera."""
    return make_hardware_recording(tmp_path_factory.mktemp("hw") / "robot.db3")
