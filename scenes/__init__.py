"""Scene files shipped with crowdrise (TOML)."""
