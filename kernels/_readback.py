"""Small device results read back into reused host buffers.

``wp.array.numpy()`` on a CUDA array allocates a host array and copies into it at every call,
and the policy update reads three results per update that way: the depth check's counts, the
hand check's hit count and the views' gains. A :class:`Readback` keeps one pinned host buffer
per device array instead, so a read is one asynchronous copy and one wait for the stream. On
the CPU it reads the array's own memory, without a copy.
"""

from __future__ import annotations

import numpy as np
import warp as wp


class Readback:
    """Reads ``source`` (a Warp array) to the host into the same buffer at every call."""

    def __init__(self, source: wp.array) -> None:
        self.source = source
        if source.device.is_cpu:
            self._pinned = None
            self.view = source.numpy()
        else:
            self._pinned = wp.empty(source.shape, dtype=source.dtype, device="cpu", pinned=True)
            self.view = self._pinned.numpy()

    def __call__(self) -> np.ndarray:
        """The source's values once the work queued before this call is done. The buffer is
        reused: copy what must outlive the next read."""
        if self._pinned is not None:
            wp.copy(self._pinned, self.source)
            wp.synchronize_stream(self.source.device)
        return self.view
