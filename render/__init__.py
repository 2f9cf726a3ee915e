"""The Embree-backed ray marcher with the paper's toon shading, writing EXR/PNG
through OpenImageIO and OpenColorIO.

Field rendered: the default field of ``procedurals`` (one primitive per skeleton:
D is the distance to the whole interpolated curve, so an isolated skeleton is a
smooth tube with no bulge at its nodes), built from the same checked world arrays
(``procedurals.field.check_skeletons`` / ``world_arrays``). ``--mode paper``
keeps that field and changes the closest-point method (section 6.2.1) and the
marching (fixed steps, bisection, forward-difference normals); the paper's literal
per-span sum of eq. 9 is offered by ``procedurals`` (``Field(mode="paper")``,
``celhair cook --mode paper``), not by the renderer.
"""
