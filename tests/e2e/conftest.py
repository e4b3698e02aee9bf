"""The API tests' fixtures (the real app under TestClient) for the slow end-to-end tests."""

from tests.api.conftest import make_client

__all__ = ["make_client"]
