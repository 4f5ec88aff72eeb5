"""Fixtures of the VLM tests; a test module loads them with
``pytest_plugins = ["conftest_vlm"]``.

``chat_server``, ``responses_server``, ``anthropic_server``: a started
:class:`vlm_servers.VLMServer`, stopped after the test. ``fake_keys``:
credentials in the environment so that the SDKs build, and no endpoint left over
from the developer's shell.
"""

import pytest
from vlm_servers import ANTHROPIC_TEST_KEY, OPENAI_TEST_KEY, VLMServer


def _served(protocol: str):
    server = VLMServer(protocol).start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture
def chat_server():
    yield from _served("chat")


@pytest.fixture
def responses_server():
    yield from _served("responses")


@pytest.fixture
def anthropic_server():
    yield from _served("anthropic")


@pytest.fixture
def fake_keys(monkeypatch):
    """Credentials the SDKs need to build, and no endpoint from the developer's shell."""
    monkeypatch.setenv("OPENAI_API_KEY", OPENAI_TEST_KEY)
    monkeypatch.setenv("ANTHROPIC_API_KEY", ANTHROPIC_TEST_KEY)
    for var in ("OPENAI_BASE_URL", "ANTHROPIC_BASE_URL", "ANTHROPIC_AUTH_TOKEN", "OPENAI_ORG_ID",
                "OPENAI_PROJECT_ID"):
        monkeypatch.delenv(var, raising=False)
