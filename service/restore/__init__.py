"""The restore engine: plan.py (pure: stored state + target -> plan) and apply.py."""
