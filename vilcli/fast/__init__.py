"""The compiled kernels of the 1 kHz path: one implementation of each hot calculation.

``kernels`` is plain Python in the subset numba compiles; ``jit`` compiles it (numba,
imported lazily, ``VIL_NO_JIT=1`` to run it as Python); ``ds`` wraps the DS velocity for
one point and the reference integration. ``alloc`` is the allocator setting the CLI makes
so that numpy's large temporaries are reused rather than faulted in afresh.
"""
