# SPDX-License-Identifier: GPL-3.0-or-later
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

MODELS = Path(__file__).resolve().parents[4] / "shared" / "models"


@pytest.fixture(scope="session")
def models_dir():
    assert MODELS.is_dir(), f"shared models not found at {MODELS}"
    return MODELS
