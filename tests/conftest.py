"""Reference quantities derived independently of the package (hand-assembled from seed
eqs. 3-5 in mass/damping/stiffness form), so physics tests never check the code against
itself."""

from __future__ import annotations

import numpy as np
import pytest

SEED = dict(m1=17.0, m2=150.0, m3=28.0, k1=360e3, k2=14740.0, k3=41e3, c2=1190.0, c3=600.0)


def mck(m1, m2, m3, k1, k2, k3, c2, c3):
    """M q'' + C q' + K q = f for q = [x1, x2, x3], read off paper eqs. 3-5."""
    M = np.diag([m1, m2, m3])
    C = np.array([[c2 + c3, -c2, -c3], [-c2, c2, 0.0], [-c3, 0.0, c3]])
    K = np.array([[k1 + k2 + k3, -k2, -k3], [-k2, k2, 0.0], [-k3, 0.0, k3]])
    return M, C, K


def first_order(M, C, K):
    """State [q', q]: the textbook companion form."""
    Minv = np.linalg.inv(M)
    return np.block([[-Minv @ C, -Minv @ K], [np.eye(3), np.zeros((3, 3))]])


@pytest.fixture
def seed_values():
    return dict(SEED)


def pytest_configure(config):
    """With xdist workers (``make test``): compile the physics core once, in the process that
    starts them, so that each worker loads numba's cache instead of compiling the same code
    at the same time (about 70 s of CPU each on a fresh clone)."""
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return
    from agents.cli.warmup import compile_kernels

    compile_kernels(training_stacks=False)  # make's install step compiled the rest
