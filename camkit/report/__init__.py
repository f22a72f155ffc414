"""Stock-vs-design reports: ``report.html`` (self-contained), ``machined.stl``,
``deviation.ply`` and, for ``camkit verify``, ``verify.json``.

Import the submodules directly (matplotlib loads only when a report is written)::

    from camkit.report.html import write_report
    from camkit.report.verify_apt import verify_apt
"""
