"""Fused multiply-add, a * b + c with one rounding, for latency-bound polynomials and products.

Warp emits one C++ statement per operation, so clang cannot contract a multiply
and an add into one instruction. ``fma`` can: on a CPU with FMA (Warp compiles
for the host's CPU) it is one instruction, half the latency of the pair, and on
CUDA it is the device's own fma. A CPU without FMA gets a correctly rounded
library call, slower but the same result.
"""

import warp as wp


@wp.func_native("return fma(a, b, c);")
def fma64(a: wp.float64, b: wp.float64, c: wp.float64) -> wp.float64:
    """a * b + c, rounded once (float64)."""
    ...


@wp.func_native("return fmaf(a, b, c);")
def fma32(a: wp.float32, b: wp.float32, c: wp.float32) -> wp.float32:
    """a * b + c, rounded once (float32)."""
    ...
