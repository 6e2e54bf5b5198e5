"""The environment API, the particle physics and the wrappers."""
