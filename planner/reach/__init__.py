"""Reaching targets with the attitude held: target sampling, reach episodes, planning."""
