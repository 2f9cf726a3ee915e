"""Skeleton to implicit surface: spline interpolation, spans and their bounds, the
blobby field and its gradient, cooking to meshes and preview curves.

Field evaluated (``field.Field``): by default one primitive per skeleton (D is the
distance to the whole interpolated curve, so an isolated skeleton is a smooth tube
of its radius); ``mode="paper"`` (``celhair cook --mode paper``) evaluates the
paper's eq. 9 literally, a sum of kernels over spans, which bulges at every node.
``field.check_skeletons`` and ``field.world_arrays`` are the one door from skeleton
prims to any field: cook, render and sim read their hair through them.
"""
