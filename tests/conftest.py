"""Shared fixtures: the URDF files every model test runs on, the paper's arm.

The plain helpers (cases, random states and payloads) live in
``model_cases.py``: tests import them from there, never from this file.
"""

from __future__ import annotations

import pytest
from model_cases import CASES, UrdfCase

from dynamics import ArmModel


@pytest.fixture(params=CASES, ids=[c.id for c in CASES])
def case(request) -> UrdfCase:
    return request.param


@pytest.fixture(scope="session")
def paper_arm() -> ArmModel:
    """The paper's arm (``urdf/paper_arm.urdf``), shared: tests only read it."""
    return ArmModel.from_urdf()
