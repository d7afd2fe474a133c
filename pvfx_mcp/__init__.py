"""pvfx: animate 3D Gaussian Splatting scenes from text, served over MCP.

The core (scene I/O, selection, executor, animation, exports) works without MCP;
``pvfx_mcp.server`` is a thin layer over it.
"""

import os

# Thread pools on a shared machine (set before numpy and torch load theirs; field workers inherit
# them). With other work on the cores, OpenMP threads that spin at every barrier made a render
# 10-30x slower (plant 256 px: 6 s instead of 0.25 s, benchmarks/bench_scale.py); passive waits
# do not. numpy's BLAS only ever sees tall, thin products here (N x 3 by 3 x 3), which one thread
# does fastest: its spinning pool took a 113k x 3 product from 10 ms to 360 ms on a busy machine.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# One thread per torch op: renders run side by side on their own threads instead
# (``pvfx_mcp.view.parallel``), which keeps the cores busier than splitting each small op.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
