"""Camera rendering (Mitsuba 3): RGB, semantic segmentation and depth for the six-camera rig.

Importing this package does not import mitsuba; :func:`simdata.render.llvm.select_variant`
runs first (inside :mod:`simdata.render.renderer`) so that a working libLLVM is chosen.
"""
