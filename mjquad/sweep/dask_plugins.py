"""A Dask worker plugin: every worker of the cluster, present or joining later, imports a sweep's
``--plugin`` modules before it runs a task (its own module, so that a sweep on local processes
never imports distributed)."""

from __future__ import annotations

from distributed import WorkerPlugin


class PluginsOnWorkers(WorkerPlugin):
    """``plugins``: module names or ``.py`` paths (:func:`mjquad.core.plugins.load`)."""

    name = "mjquad-plugins"

    def __init__(self, plugins):
        self.plugins = tuple(plugins)

    def setup(self, worker) -> None:
        from mjquad.core import plugins as plug

        plug.load_all(self.plugins)
