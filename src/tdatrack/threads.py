"""Torch's intra-op thread count held for a block of work.

The count changes the rounding of the network's sums (about 1e-4 px in the boxes), so runs that
must compare hold it fixed; and a run that sets it must not leave it changed for its caller.
Kept free of heavy imports: speed measurements import it into processes that never load torch.
"""

from __future__ import annotations

from contextlib import contextmanager


@contextmanager
def torch_threads(threads: int | None = None):
    """``threads`` torch threads inside the block (None: as they are), and the count from before
    it back after it, whatever the block set. ``@torch_threads()`` does the same for a function."""
    import torch

    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)
