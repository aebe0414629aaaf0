"""The host readback of small kernel results (kernels/_readback.py) on the CPU backend; the CUDA
case, a reused pinned buffer, is in tests/test_kernels_cuda.py."""

import numpy as np
import warp as wp

from nbv_mj.kernels._readback import Readback


def test_on_the_cpu_a_readback_reads_the_arrays_own_memory():
    a = wp.zeros(4, dtype=wp.int32, device="cpu")
    read = Readback(a)
    a.fill_(5)  # written through Warp, seen without a copy
    assert np.all(read() == 5)
    read.view[0] = 0  # and the view writes the array
    assert a.numpy()[0] == 0
