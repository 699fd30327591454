"""The tolerance report of a grid run: ``summary.json``, figures (PNG) and ``report.html``.

Modules: :mod:`~rig.report.data` (reading the store), :mod:`~rig.report.summary`,
:mod:`~rig.report.region` (the agreement rule), :mod:`~rig.report.figures` and
:mod:`~rig.report.figures_colour` (matplotlib), :mod:`~rig.report.swatches` (sRGB),
:mod:`~rig.report.html` and :mod:`~rig.report.sections` (the page),
:mod:`~rig.report.write` (all of it); a tune run's report :mod:`~rig.report.tune` (one
luminaire) and :mod:`~rig.report.lighting_tune` (several, ``rig tune --targets``); a gains
run's :mod:`~rig.report.gains`. Schema and reading guide: ``docs/report.md``.
"""

from rig.report.write import write_report

__all__ = ["write_report"]
