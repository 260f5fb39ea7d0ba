"""Studies: a grid of task x algorithm x seed run as ordinary runs, then compared (the paper's tables and figures).

- :mod:`.spec`    StudySpec (file or preset), its members as RunConfigs, the cost estimate
- :mod:`.runner`  run a study's members (several at once; completed ones skipped, interrupted ones resumed), status
- :mod:`.stats`   curves, final mean/std, average ranks, Wilcoxon signed-rank, evaluations-to-target, tau
- :mod:`.report`  the Markdown report with PNG figures
"""
