"""``drlr report``: the runs it reads (:mod:`~drlr.report.runs`), statistics over seeds
(:mod:`~drlr.report.stats`), figures (:mod:`~drlr.report.figures`) and the verb with its tables
(:mod:`~drlr.report.command`)."""
