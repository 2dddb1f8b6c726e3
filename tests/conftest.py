import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("PYTHONUNBUFFERED", "1")
ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session", autouse=True)
def _warp_quiet():
    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    wp.init()


# the contract's checker: the shared one (the authority) where it is beside the checkout, else the copy
CHECKER = next(p for p in (SHARED / "tools" / "check_run.py", ROOT / "tests" / "contract" / "check_run.py")
               if p.is_file())


@pytest.fixture
def checker() -> Path:
    return CHECKER


@pytest.fixture
def shared() -> Path:
    if not SHARED.is_dir():
        pytest.skip("../shared (references, check_run.py) is not beside this checkout")
    return SHARED
