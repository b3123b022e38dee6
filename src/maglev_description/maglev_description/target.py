"""The compiled numerics' target: baseline x86-64 (numba's ``generic`` CPU), not the host's.

numba compiles for the host CPU by default, and code built with FMA or AVX-512 rounds sums and
products differently from code built without them: a lockstep run on one machine did not
reproduce, bit for bit, the reference bag made on another (the first estimate differed in the
11th digit). Each package that compiles imports this module first (its ``__init__``), before
numba is imported; a ``NUMBA_CPU_NAME`` the user set wins."""

import os

os.environ.setdefault("NUMBA_CPU_NAME", "generic")
