"""Outside reference implementations used as benchmark peers (optional dependencies)."""
