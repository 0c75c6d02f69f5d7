import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("HUMANGEN_PROGRESS", "0")


@pytest.fixture(scope="session")
def cmu():
    from humangen.datasets import load_dataset

    return load_dataset("cmu-walk")


def shipped(sub: str) -> Path:
    """A path under the project root that the project ships (data/...): its absence is a failure, not a skip."""
    p = ROOT / sub
    assert p.exists(), f"{p}: shipped data missing"
    return p
