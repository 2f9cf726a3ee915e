"""The farm: ``celhair render``, ``cook`` and ``sim`` split into chunks and run as
celhair processes on Dask distributed, with job export for OpenCue and Open Job
Description. Needs ``pip install 'celhair[farm]'`` (and ``celhair[opencue]`` for
``--opencue``)."""
