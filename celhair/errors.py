"""The one error type users see: a single line naming the file, the prim, what is
wrong and how to fix it. The CLI prints it and exits with status 2."""

from __future__ import annotations

from os import PathLike


class CelHairError(Exception):
    """Bad input or an impossible request, reported on one line.

    Parameters
    ----------
    what : str
        What is wrong, e.g. ``"primvars:celhair:radius has 11 values for 12 points"``.
    file : path-like, optional
        The file the problem was found in.
    prim : str, optional
        The prim path, when the problem belongs to one prim.
    fix : str, optional
        How to fix it, e.g. ``"author one radius per curve vertex"``.
    """

    def __init__(
        self,
        what: str,
        *,
        file: str | PathLike[str] | None = None,
        prim: str | None = None,
        fix: str | None = None,
    ) -> None:
        self.what = what
        self.file = None if file is None else str(file)
        self.prim = None if prim is None else str(prim)
        self.fix = fix
        super().__init__(str(self))

    def __str__(self) -> str:
        where = ": ".join(part for part in (self.file, self.prim) if part)
        text = f"{where}: {self.what}" if where else self.what
        text = " ".join(text.split())  # always one line
        return f"{text}; {' '.join(self.fix.split())}" if self.fix else text

    def located(self, *, file: str | PathLike[str] | None = None, prim: str | None = None) -> CelHairError:
        """Return a copy with the file and/or prim filled in where they were unknown."""
        return CelHairError(
            self.what,
            file=self.file if self.file is not None else file,
            prim=self.prim if self.prim is not None else prim,
            fix=self.fix,
        )
