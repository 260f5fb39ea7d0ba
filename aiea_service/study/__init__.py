"""Studies: a grid of task x algorithm x seed run as ordinary runs, then compared (the paper's tables and figures).

- :mod:`.spec`    StudySpec (file or preset), its members as RunConfigs, the cost estimate
- :mod:`.runner`  run a study's members (several at once; completed ones skipped, interrupted ones resumed), status
- :mod:`.stats`   pure statistics: curves, finals, bands, ranks, Wilcoxon signed-rank, evaluations-to-reach
- :mod:`.members` reading a study: members' rows, curves and cost from the archive
- :mod:`.tables`  the report's tables (finals, Wilcoxon counts, evaluations-to-target, cost, tau) and report.json
- :mod:`.report`  the Markdown report with PNG figures
"""
