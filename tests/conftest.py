import os
from pathlib import Path

import pytest

os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("GAITCAST_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The read-only shared data folder (../shared/data); tests skip with a reason without it."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder not found at {SHARED_DATA} (set GAITCAST_SHARED_DATA)")
    return SHARED_DATA


def pytest_collection_modifyitems(session, config, items):
    """Test folders are not packages (helpers import siblings by name), so test file basenames
    must be unique across tests/: pytest would otherwise refuse to collect the second one."""
    seen = {}
    for item in items:
        path = Path(str(item.fspath))
        other = seen.setdefault(path.name, path)
        if other != path:
            raise pytest.UsageError(f"test file names must be unique: {other} and {path}")


# An illegal host-state transition raises in the suite (gaitcast.online.host_state).
os.environ.setdefault("GAITCAST_STRICT_TRANSITIONS", "1")
