"""The robots shipped with fjr_pin (URDF plus spring/motor TOML), importable as package data."""
