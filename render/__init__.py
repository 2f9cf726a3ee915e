"""The Embree-backed ray marcher with the paper's toon shading, writing EXR/PNG
through OpenImageIO and OpenColorIO."""
