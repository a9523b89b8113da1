"""Thin rclpy nodes: parameters, publishers and callbacks that call nbvs_ros.core."""

import os

#: A node graph is a dozen Python processes on one PC.  OpenBLAS (numpy's and scipy's) starts a
#: pool of one thread per core in each of them when it is loaded, and those threads spin after
#: every call: on a 2-core machine that cost ~0.1 s of CPU per process start and ~8 % of a
#: short session's CPU (benchmarked in docs/testing.md), for matrices a node multiplies in
#: microseconds.  One BLAS thread per node, unless the environment says otherwise; it only
#: takes effect if numpy is not loaded yet (a node's entry point imports this package first).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
