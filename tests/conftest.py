import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` test material, found through TDATRACK_SHARED; skip without it."""
    root = os.environ.get("TDATRACK_SHARED")
    if not root or not Path(root).is_dir():
        pytest.skip("TDATRACK_SHARED not set or missing: shared test data unavailable")
    return Path(root).resolve()
