"""A frozen copy of the kick kernel at main's a4b276f (integrator.py and model.py verbatim but
for the model's cache hook, the batch loop of simulate.py in batch.py): the baseline of every
"x a4b276f" ratio of bench/bench_kernel.py, measured in the same process. Never edited."""
