"""celhair: anime-style (cel-look) hair for USD pipelines.

Hair is a set of skeleton curves whose nodes carry a blobby radius and weight;
the surface is the iso-surface of a sum of compact density kernels around the
spline-interpolated skeletons, so wisps split and merge as skeletons move.
Importing this package registers the CelHair USD schema plugin and validators.
"""

from importlib.metadata import PackageNotFoundError, version

from celhair.schemas import register_plugin

try:
    __version__ = version("celhair")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

register_plugin()

__all__ = ["__version__", "register_plugin"]
