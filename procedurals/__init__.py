"""Skeleton to implicit surface: spline interpolation, spans and their bounds, the
blobby field and its gradient, cooking to meshes and preview curves."""
