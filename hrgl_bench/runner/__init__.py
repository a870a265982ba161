"""The benchmark runner: suites (TOML) -> jobs -> executors (local pool, Ray) -> job directories -> tables and plots.

* :mod:`~hrgl_bench.runner.suites`: suite files, validated with file, line and key in every error;
* :mod:`~hrgl_bench.runner.profiles`: the smoke, quick and paper budgets;
* :mod:`~hrgl_bench.runner.executor`: where jobs run;
* :mod:`~hrgl_bench.runner.results`: job directories, atomic writes and the resume rules;
* :mod:`~hrgl_bench.analysis.stats`: IQM and stratified-bootstrap confidence intervals;
* :mod:`~hrgl_bench.analysis.report` and :mod:`~hrgl_bench.analysis.plots`: tables and figures;
* :mod:`~hrgl_bench.runner.run` (and :mod:`hrgl_bench.cli.runner`): the ``run``, ``report``, ``list`` and
  ``eval`` commands.
"""
