"""What a benchmark records about the machine it ran on (``backend/machine.py``)."""

from backend.machine import cpu_flags, machine_info

__all__ = ["cpu_flags", "machine_info"]
