"""`hgeo sweep`: a model's metrics as a function of one scene factor (controlled stress tests).

`sweepfile` reads and checks a sweep file, `overrides` applies a factor value to the parsed base
scene table, `prepare` generates one held-out set per value through simdata, `run` scores
checkpoints (and the oracle) on every set, reusing finished scores, and `plot` draws the curves.
docs/sweeps.md describes the file and the shipped sweeps (configs/sweeps/).
"""
