"""How much memory is available, and a refusal of allocations that cannot fit in it."""

from __future__ import annotations

import os


def available_memory_bytes() -> int | None:
    """Memory the system can give this process now, in bytes (``None`` if unknown).

    Linux: ``MemAvailable`` of ``/proc/meminfo`` (free memory plus reclaimable caches);
    elsewhere the free physical pages (``os.sysconf``), where the platform reports them.
    """
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def check_fits_in_memory(n_entries: int, bytes_per_entry: int, what: str) -> None:
    """Raise ``ValueError`` if ``n_entries * bytes_per_entry`` exceeds the available memory.

    :param n_entries: number of entries to allocate
    :param bytes_per_entry: bytes each entry takes (all arrays of that size together)
    :param what: what is being allocated, for the message
    """
    needed = int(n_entries) * int(bytes_per_entry)
    available = available_memory_bytes()
    if available is not None and needed > available:
        raise ValueError(
            f"the {what} would have {int(n_entries):,} entries, {needed:,} bytes "
            f"({needed / 1e9:.3g} GB at {bytes_per_entry} bytes each), but only "
            f"{available:,} bytes ({available / 1e9:.3g} GB) are available: use fewer bins "
            "or action levels"
        )
