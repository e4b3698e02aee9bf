"""The REST API of the daemon (FastAPI): `create_app(settings)` builds it."""
