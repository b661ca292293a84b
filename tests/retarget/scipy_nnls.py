#!/usr/bin/env python3
"""Independent NNLS reference: solves every problem in a file with scipy.optimize.nnls.
Input: first line "m n count", then per problem m*n values of A (row-major) and m values of y.
Output: per problem its n solution values on one line."""
import sys

import numpy as np
from scipy.optimize import nnls

src, dst = sys.argv[1], sys.argv[2]
with open(src) as f:
    m, n, count = (int(v) for v in f.readline().split())
    data = np.array(f.read().split(), dtype=float)
out = []
at = 0
for _ in range(count):
    a = data[at:at + m * n].reshape(m, n)
    at += m * n
    y = data[at:at + m]
    at += m
    x, _ = nnls(a, y, maxiter=50 * n)
    out.append(" ".join(repr(float(v)) for v in x))
with open(dst, "w") as f:
    f.write("\n".join(out) + "\n")
