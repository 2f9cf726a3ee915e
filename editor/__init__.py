"""The skeleton editor: a headless editing model (:class:`Session`) and the Qt window
(``celhair edit``) that drives it."""

from celhair.editor.session import Session

__all__ = ["Session"]
