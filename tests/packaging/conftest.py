"""The project's wheel, built once a session: the wheel's own test and the core install's
install the same file into venvs of their own (each build copies the sources and compiles
the ray kernel, some 10-20 s)."""

import pytest

from tests.packaging.test_wheel import build_wheel


@pytest.fixture(scope="session")
def wheel(tmp_path_factory):
    return build_wheel(tmp_path_factory.mktemp("wheel-build"))
