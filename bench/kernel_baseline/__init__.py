"""A frozen copy of the kick kernel as it stood before the speed work (integrator.py and
model.py verbatim, the batch loop of simulate.py below): the baseline every ratio of
bench/bench_kernel.py is measured against, in the same process. Never edited."""
