"""simguard.service: training, replay memory, storage, restore engine, daemon and API."""
