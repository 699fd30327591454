"""The exception family of :mod:`sim`."""


class SimError(Exception):
    """Base of every error raised by :mod:`sim`."""


class SpectrumError(SimError, ValueError):
    """Spectral input that cannot be used: wrong shape, NaN/inf, bad grid."""


class WavelengthError(SpectrumError):
    """Wavelengths that are not finite and strictly increasing; ``index`` is the first bad one."""

    def __init__(self, detail: str, index: int):
        super().__init__(f"wavelengths: value #{index}: {detail}")
        self.detail, self.index = detail, index


class ColourInputError(SimError, ValueError):
    """A colour computation asked with arguments that have no meaning: a white of no
    luminance, an unknown ΔE method, a colour difference that is negative or NaN."""


class UndefinedColourError(SimError, ValueError):
    """Relative colour asked for a stimulus whose luminance integral is not positive.

    ``K = 100 / sum(S * ybar * dlambda)`` has no value when that sum is zero
    (or negative, as noise can make it). ``indices`` holds the offending rows.
    """

    def __init__(self, message: str, indices=()):
        super().__init__(message)
        self.indices = tuple(int(i) for i in indices)


def describe_rows(indices, names=None, limit: int = 5) -> str:
    """Name up to ``limit`` offending rows, by name where names are known."""
    indices = [int(i) for i in indices]
    shown = [repr(names[i]) if names is not None else f"#{i}" for i in indices[:limit]]
    more = f" and {len(indices) - limit} more" if len(indices) > limit else ""
    return ", ".join(shown) + more


class SceneError(SimError, ValueError):
    """A scene that cannot be rendered: bad geometry, material, luminaire, camera or sensor."""


class RenderError(SimError, ValueError):
    """Render settings, transport methods or patterns that cannot be used."""


class PhotometryError(SimError, ValueError):
    """A photometric file (IES LM-63, EULUMDAT) or table that cannot be used.

    The message names the file, the line (when there is one), what was expected
    there and what was found; the same parts are kept as attributes.
    """

    def __init__(self, source: str, line: int | None, expected: str, found: str | None = None,
                 hint: str | None = None):
        where = f"{source}: line {line}" if line is not None else f"{source}"
        message = f"{where}: expected {expected}"
        if found is not None:
            message += f", found {found}"
        if hint:
            message += f" ({hint})"
        super().__init__(message)
        self.source, self.line, self.expected, self.found, self.hint = (
            source, line, expected, found, hint)
